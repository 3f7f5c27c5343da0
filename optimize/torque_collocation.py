"""Point-to-point motion driven by ideal joint torques, by trapezoidal direct collocation: the
problem OpenSim Moco can state on the exported model as it is (bench/bench_moco.py races the two).

Problem (the same on both sides, docs/opensim.rst "Moco race")::

    minimise   J = ∫_0^T |τ(t)|² dt          (τ: generalised forces on θa, θs, N m; Moco's
                                               MocoControlGoal of two CoordinateActuators, optimal force 1 N m)
    subject to q̇ = q̇,  q̈ = f(q, q̇) + M(q)⁻¹ τ  (the relaxed-patient reduction f_rhs_passive with
                                               relaxed ligaments, δ2 = 0, and static passive muscles;
                                               M the model's mass matrix about the two axes)
               q(0) = q0, q(T) = q1, q̇(0) = q̇(T) = 0, q in the model's range, |q̇| ≤ v_max, |τ| ≤ τ_max

Transcription (Moco's "trapezoidal" scheme): states and controls at the N + 1 mesh points,
x_{k+1} - x_k = h/2 (ẋ_k + ẋ_{k+1}), J by the trapezoidal rule. The model enters once per node
through one SX function (mapped), Ipopt with the exact Hessian. The ligament law is exact (no
smoothing) unless ``ligament_smoothing`` > 0.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class TorqueResult:
    t: np.ndarray
    q: np.ndarray  # (N+1) x 2, rad (θa, θs)
    qdot: np.ndarray
    tau: np.ndarray  # (N+1) x 2, N m on (θa, θs)
    cost: float  # J by the trapezoidal rule
    iterations: int
    status: str
    success: bool
    build_time_s: float
    solve_time_s: float
    ligament_smoothing: float = 0.0  # strain width of the ligament law inside the NLP (0: exact)
    coarse_intervals: int = 0  # > 0: started from the solution on this coarser mesh (solve_by_mesh_continuation)
    coarse_iterations: int = 0  # its Ipopt iterations (included in ``iterations``; its times in the times)


def effort(t, tau) -> float:
    """``J = ∫ |τ|² dt`` by the trapezoidal rule on the mesh (the one law both solutions are scored by)."""
    t, tau = np.asarray(t, float), np.asarray(tau, float)
    return float(np.trapezoid(np.sum(tau**2, axis=1), t))


def node_dynamics(model) -> ca.Function:
    """(x = [q; q̇], τ, p) -> ẋ: the relaxed-patient dynamics with relaxed ligaments plus M⁻¹ τ."""
    n_lig = len(model.ligament_names)
    x = ca.SX.sym("x", 4)
    tau = ca.SX.sym("tau", 2)
    p = ca.SX.sym("p", len(model.p_nominal))
    xdot, _, _ = model.f_rhs_passive(ca.vertcat(x, ca.DM.zeros(n_lig)), ca.DM.zeros(6), p)
    M = model.f_mass_matrix(x[0:2])
    qdd = xdot[2:4] + ca.solve(M, tau)
    return ca.Function("torque_dynamics", [x, tau, p], [ca.vertcat(x[2:4], qdd)], {"cse": True})


class TorquePointToPoint:
    """The NLP for one mesh (N intervals); ``solve`` for start, target, duration and bounds."""

    def __init__(self, model, n_intervals: int = 50, ligament_smoothing: float = 0.0, tol: float = 1e-6,
                 max_iter: int = 1000, compiled: bool = False, hessian: str = "exact"):
        """``compiled``: the node function and its derivatives as C (anklecore.compiled, cached on
        disk; compiling its second derivatives took over 10 min at -O1 here, so the default is
        casadi's virtual machine); ``hessian``: "exact" or "limited-memory"."""
        t0 = time.perf_counter()
        if ligament_smoothing:
            model = model.with_ligament_smoothing(ligament_smoothing)
        self.model, self.N, self.ligament_smoothing = model, int(n_intervals), float(ligament_smoothing)
        N = self.N
        f = node_dynamics(model)
        if compiled:
            from anklecore.compiled import compiled_function

            f = compiled_function(f, derivatives="all" if hessian == "exact" else "reverse")
        X = ca.MX.sym("X", 4, N + 1)
        U = ca.MX.sym("U", 2, N + 1)
        T = ca.MX.sym("T")
        P = ca.MX.sym("P", len(model.p_nominal))
        h = T / N
        Xdot = f.map(N + 1)(X, U, ca.repmat(P, 1, N + 1))
        defects = X[:, 1:] - X[:, :-1] - h / 2 * (Xdot[:, 1:] + Xdot[:, :-1])
        u2 = ca.sum1(U**2)
        J = h * (ca.sum2(u2) - (u2[0] + u2[N]) / 2)
        nlp = {"x": ca.veccat(X, U), "p": ca.vertcat(T, P), "f": J, "g": ca.vec(defects)}
        ipopt = {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": max_iter, "mu_strategy": "adaptive",
                 "hessian_approximation": hessian}
        self.solver = ca.nlpsol("torque_p2p", "ipopt", nlp, {"print_time": False, "ipopt": ipopt})
        self.build_time_s = time.perf_counter() - t0

    def solve(self, start, target, duration_s: float, v_max: float = 10.0, tau_max: float = 100.0,
              q_bounds=None, guess=None, p=None) -> TorqueResult:
        """Rest to rest from ``start`` to ``target`` (θa, θs rad). ``guess``: (q, q̇, τ) at the nodes;
        default the straight line at constant speed with zero torque. ``p``: the model parameters
        (default nominal)."""
        N, m = self.N, self.model
        lo, hi = (m.q_lower, m.q_upper) if q_bounds is None else (np.asarray(b, float) for b in q_bounds)
        q0, q1 = np.asarray(start, float), np.asarray(target, float)
        lbX = np.tile(np.r_[lo, -v_max, -v_max][:, None], (1, N + 1))
        ubX = np.tile(np.r_[hi, v_max, v_max][:, None], (1, N + 1))
        lbX[:, 0] = ubX[:, 0] = np.r_[q0, 0.0, 0.0]
        lbX[:, N] = ubX[:, N] = np.r_[q1, 0.0, 0.0]
        lbU, ubU = np.full((2, N + 1), -tau_max), np.full((2, N + 1), tau_max)
        if guess is None:
            s = np.linspace(0.0, 1.0, N + 1)
            qg = q0[None, :] + np.outer(s, q1 - q0)
            qdg = np.tile((q1 - q0) / duration_s, (N + 1, 1))
            guess = (qg, qdg, np.zeros((N + 1, 2)))
        x0 = np.r_[np.vstack([guess[0].T, guess[1].T]).ravel(order="F"), np.asarray(guess[2]).T.ravel(order="F")]
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, p=np.r_[duration_s, m.p_nominal if p is None else np.asarray(p, float)],
                          lbx=np.r_[lbX.ravel(order="F"), lbU.ravel(order="F")],
                          ubx=np.r_[ubX.ravel(order="F"), ubU.ravel(order="F")], lbg=0, ubg=0)
        solve_time = time.perf_counter() - t0
        st = self.solver.stats()
        z = np.asarray(sol["x"]).ravel()
        Xv = z[:4 * (N + 1)].reshape((N + 1, 4))
        Uv = z[4 * (N + 1):].reshape((N + 1, 2))
        t = np.linspace(0.0, duration_s, N + 1)
        return TorqueResult(t, Xv[:, 0:2], Xv[:, 2:4], Uv, effort(t, Uv), int(st["iter_count"]),
                            str(st["return_status"]), bool(st["success"]), self.build_time_s, solve_time,
                            self.ligament_smoothing)


def _resampled(result: TorqueResult, n_intervals: int):
    """(q, q̇, τ) of ``result`` linearly interpolated onto n_intervals equal intervals."""
    t = np.linspace(result.t[0], result.t[-1], n_intervals + 1)
    return tuple(np.column_stack([np.interp(t, result.t, v[:, j]) for j in range(v.shape[1])])
                 for v in (result.q, result.qdot, result.tau))


def solve_by_mesh_continuation(model, n_intervals: int, start, target, duration_s: float, *,
                               coarse_intervals: int = 8, **options) -> TorqueResult:
    """The N-interval problem started from its own solution on a coarse mesh (interpolated), not from
    the straight line: a smarter initial guess for the same NLP. The foot on its ligaments is a lightly
    damped oscillator, and from the straight line Ipopt can settle in a local optimum of the fine mesh
    whose swing is out of phase (seen at N = 20: J 3.5 % above Moco's; from the coarse solution 0.5 %).
    ``options``: TorquePointToPoint's (ligament_smoothing, tol, ...) and solve's (v_max, tau_max,
    q_bounds, p). The returned times and iterations include the coarse problem's."""
    build_keys = ("ligament_smoothing", "tol", "max_iter", "compiled", "hessian")
    build = {k: v for k, v in options.items() if k in build_keys}
    solve = {k: v for k, v in options.items() if k not in build_keys}
    fine = TorquePointToPoint(model, n_intervals, **build)
    if coarse_intervals <= 0 or coarse_intervals >= n_intervals:
        return fine.solve(start, target, duration_s, **solve)
    coarse = TorquePointToPoint(model, coarse_intervals, **build).solve(start, target, duration_s, **solve)
    if not coarse.success:
        return fine.solve(start, target, duration_s, **solve)
    r = fine.solve(start, target, duration_s, guess=_resampled(coarse, n_intervals), **solve)
    return replace(r, iterations=r.iterations + coarse.iterations, build_time_s=r.build_time_s + coarse.build_time_s,
                   solve_time_s=r.solve_time_s + coarse.solve_time_s, coarse_intervals=int(coarse_intervals),
                   coarse_iterations=coarse.iterations)
