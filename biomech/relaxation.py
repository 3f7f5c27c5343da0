"""The ligaments' viscoelastic state along a recorded motion (thesis (5.4)-(5.6)).

A ligament stretched and then held does not carry its steady-state tension at once: the serial
spring's share relaxes through the damper c2 with a time constant of about a second
(``RELAXATION_TIME_DEFAULT``, biomech.ligament). A quasi-static hold of an assessment that lasts
about as long as that time constant therefore measures more than the steady state f_static
gives: on the simulated robot 2-3 N more in CFL, LTaCL and ATCL after 1.2 s holds in inversion,
0.1-0.2 N m about the subtalar axis. This module integrates the state delta2 of every ligament
along a sampled pose history with the model's own state equation (``AnkleModel.f_rhs_passive``,
(5.6)), so that the moment at a hold can be computed as the tissue carries it there.

Scheme: linearly implicit Euler per ligament (each delta2 only feeds its own rate),
    delta2_{k+1} = delta2_k + h r / (1 - h dr/d delta2),  r = delta2_dot(q_{k+1}, (q_{k+1} - q_k)/h, delta2_k),
L-stable for the stiff exponential branch, exact where f2 = 0 (a slack serial spring).
The path-length change enters through qdot = (q_{k+1} - q_k)/h, so over a step the state follows
the path exactly to first order. Everything is a casadi expression of (q, p): a calibration
differentiates the whole history with respect to the fitted parameters.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


def length_step(model) -> ca.Function:
    """``(L_prev, L, delta2, h, p) -> (delta2_next, t_lig)``: one step of every ligament's state
    equation over ``h`` s while its path goes from ``L_prev`` to ``L`` (m), and the tensions (N) at
    the new state (``AnkleModel.f_ligament_laws``, the laws the foot's dynamics use)."""
    n = model.n_lig
    L_prev, L, d2 = ca.SX.sym("L_prev", n), ca.SX.sym("L", n), ca.SX.sym("delta2", n)
    h, p = ca.SX.sym("h"), ca.SX.sym("p", model.p_nominal.size)
    L_dot = (L - L_prev) / h
    _, rate = model.f_ligament_laws(L, L_dot, d2, p)
    # diagonal of d rate / d delta2 (each ligament's rate depends on its own state only)
    slope = ca.vertcat(*[ca.jacobian(rate[k], d2[k]) for k in range(n)]) if n else ca.SX(0, 1)
    d2_next = d2 + h * rate / (1.0 - h * slope)
    t_lig, _ = model.f_ligament_laws(L, L_dot, d2_next, p)
    return ca.Function("ligament_length_step", [L_prev, L, d2, h, p], [d2_next, t_lig],
                       ["L_prev", "L", "delta2", "h", "p"], ["delta2_next", "t_lig"])


def moment_at_rest(model) -> ca.Function:
    """``(q, delta2, p) -> Q_int``: the model's passive joint moment (N m) at rest at pose q with the
    ligaments in state delta2 (ligaments, passive muscles, gravity; a holding moment is -Q_int)."""
    q, d2 = ca.SX.sym("q", 2), ca.SX.sym("delta2", model.n_lig)
    p = ca.SX.sym("p", model.p_nominal.size)
    x_dot = model.f_rhs_passive(ca.vertcat(q, ca.SX.zeros(2), d2), ca.DM.zeros(6), p)[0]
    return ca.Function("moment_at_rest", [q, d2, p], [ca.mtimes(model.f_mass_matrix(q), x_dot[2:4])],
                       ["q", "delta2", "p"], ["Q_int"])          # at rest M qdd = Q_int


def ligament_state_step(model) -> ca.Function:
    """``(q_prev, q, delta2, h, p) -> (delta2_next, t_lig, Q_int)``: :func:`length_step` along the
    paths from pose ``q_prev`` to ``q`` (rad), and the joint moment at rest at the new state."""
    n = model.n_lig
    q_prev, q = ca.SX.sym("q_prev", 2), ca.SX.sym("q", 2)
    d2, h = ca.SX.sym("delta2", n), ca.SX.sym("h")
    p = ca.SX.sym("p", model.p_nominal.size)
    d2_next, t_lig = length_step(model)(model.f_lengths(q_prev, p)[0], model.f_lengths(q, p)[0], d2, h, p)
    return ca.Function("ligament_state_step", [q_prev, q, d2, h, p], [d2_next, t_lig, moment_at_rest(model)(q, d2_next, p)],
                       ["q_prev", "q", "delta2", "h", "p"], ["delta2_next", "t_lig", "Q_int"])


def resample_history(t, q, step: float):
    """Block means of a pose recording ``q`` (n x 2) at times ``t`` (s) over blocks of about
    ``step`` s (sensor noise averages out; the relaxation is resolved as long as ``step`` is well
    below the ligaments' time constants). Returns (t_blocks, q_blocks, block index of every sample)."""
    t = np.asarray(t, float).ravel()
    q = np.asarray(q, float).reshape(-1, 2)
    block = np.floor((t - t[0]) / step + 1e-9).astype(int)
    _, block = np.unique(block, return_inverse=True)
    counts = np.bincount(block)
    t_b = np.bincount(block, weights=t) / counts
    q_b = np.stack([np.bincount(block, weights=q[:, j]) / counts for j in range(2)], axis=1)
    return t_b, q_b, block


def state_history(model, t, q, p=None, p_paths=None, at=None):
    """The ligament states and tensions along the pose history (t: n s, q: n x 2 rad), starting
    relaxed (delta2 = 0, the foot at rest before the recording) at the first pose, and Q_int there.
    ``p``: numbers (None: the model's nominal) or a casadi expression (then the outputs are
    expressions of it); the path lengths are evaluated once, as numbers, at ``p_paths`` (default:
    ``p`` if numeric, else the nominal): a fit of rest lengths or stiffnesses does not move the paths.
    ``at``: the sample indices where Q_int is wanted (None: all).
    Returns (delta2 (n_lig x n), t_lig (n_lig x n), Q_int (2 x len(at))) as casadi matrices."""
    t = np.asarray(t, float).ravel()
    q = np.asarray(q, float).reshape(-1, 2)
    n = t.size
    p = ca.DM(model.p_nominal) if p is None else p
    if p_paths is None:
        p_paths = np.asarray(p, float).ravel() if isinstance(p, (ca.DM, np.ndarray)) else model.p_nominal
    L = np.asarray(model.f_lengths.map(n)(q.T, np.repeat(np.asarray(p_paths, float).reshape(-1, 1), n, axis=1))[0])
    h = np.diff(t, prepend=t[0] - (t[1] - t[0] if n > 1 else 1.0))
    L_prev = np.hstack([L[:, :1], L[:, :-1]])
    scan = length_step(model).mapaccum("ligament_state_history", n, [2], [0])
    P = ca.repmat(p, 1, n)
    d2, t_lig = scan(ca.DM(L_prev), ca.DM(L), ca.DM.zeros(model.n_lig), ca.DM(h).T, P)
    at = np.arange(n) if at is None else np.asarray(at, int).ravel()
    idx = [int(i) for i in at]
    Q = moment_at_rest(model).map(len(idx))(ca.DM(q[idx].T), d2[:, idx], ca.repmat(p, 1, len(idx)))
    return d2, t_lig, Q


#: steps of one compiled piece of a history (calibration): a recording is a chain of such pieces,
#: so every recording uses the same compiled function, and its (dense) Jacobian sparsity stays small
CHUNK_STEPS = 128


def relaxation_excess_chunk(model, p_of_x: ca.Function, n_steps: int = CHUNK_STEPS) -> ca.Function:
    """``(L_prev, L, h, delta2_in, x) -> (delta2_out, excess)``: ``n_steps`` steps of every
    ligament's state along a recorded path-length history (L_prev, L: n_lig x n_steps, m; h:
    1 x n_steps, s) from the state ``delta2_in``, and each ligament's tension less its steady-state
    tension at the same length (n_lig x n_steps, N), with the parameters ``p_of_x(x)`` (e.g. the
    defaults with fitted relative deviations x). The joint-moment share of the excess is
    R(q)^T excess (R: the moment arms)."""
    n = model.n_lig
    x = ca.MX.sym("x", p_of_x.size1_in(0))
    L_prev, L = ca.MX.sym("L_prev", n, n_steps), ca.MX.sym("L", n, n_steps)
    h, d2_in = ca.MX.sym("h", 1, n_steps), ca.MX.sym("delta2_in", n)
    P = ca.repmat(p_of_x(x), 1, n_steps)
    d2, t_lig = length_step(model).mapaccum("ligament_state_history", n_steps, [2], [0])(L_prev, L, d2_in, h, P)
    steady = model.f_ligament_laws.map(n_steps)(L, ca.DM.zeros(n, n_steps), ca.DM.zeros(n, n_steps), P)[0]
    return ca.Function("ligament_relaxation_chunk", [L_prev, L, h, d2_in, x], [d2[:, -1], t_lig - steady],
                       ["L_prev", "L", "h", "delta2_in", "x"], ["delta2_out", "excess"])
