"""Personalising the ankle model from a passive range-of-motion assessment (robot_interface.assessment).

Data: quasi-static points (joint angles q_i, the generalised joint moments Q_i that the robot applied
to hold the relaxed foot there). At each point the model's statics give Q_i + Q_int(q_i, p) = 0
(``AnkleModel.f_static``: ligaments, passive muscles, gravity). Selected entries of p are fitted as
relative deviations x_j = p_j / p0_j - 1 from the defaults p0 by the MAP problem

    min_x  1/2 sum_i r_i^T C_i^-1 r_i  +  1/2 sum_j (x_j / prior_j)^2,   r_i = Q_i + Q_int(q_i, p(x))

(prior_j = ``PRIOR_REL_STD`` of the parameter's kind: the regularisation toward the defaults),
solved by Ipopt (inside casadi) with exact derivatives of the model's own casadi Functions.
C_i = sigma_Q^2 I + sigma_q^2 K_i K_i^T is the residual's covariance with errors in both
variables (the "effective variance" of errors-in-variables regression): the moment noise
sigma_Q = ``MOMENT_SIGMA_NM`` plus the robot's foot-pose uncertainty sigma_q = ``POSE_SIGMA_RAD``
carried through the ankle's stiffness K_i = dQ_int/dq at the defaults. Near a range end the ankle
stiffens to several N m/deg, where a pose error of a tenth of a degree is a moment error larger
than the load cells' noise; without this weighting those points would bias the fit.

Uncertainty at the optimum x*: the Gauss-Newton (Fisher) information of the whitened residual
F = J^T J / s^2 (J = d C^-1/2 r / dx, s^2 = SSR / (m - n) the residual variance); the reported
``std`` is the posterior one, sqrt(diag((F + P^-1)^-1)) (P: the prior covariance), in the
parameter's units. A parameter is ``identifiable`` when the data alone determine it: its marginal
relative standard deviation from F alone, sqrt(diag(F^+)), is below ``IDENTIFIABLE_REL_STD``
(F^+ drops eigen-directions with eigenvalue below 1e-12 of the largest: those carry no data).
A ligament that stays slack over the whole assessed range has no effect on any Q_i and is reported
not identifiable.

The tissue's memory (``PoseHistory``): a hold of about a second is not long enough for a stretched
ligament to relax to its steady state (the relaxation time of (5.6) is ~1 s), so a hold measures
more than f_static. Given the whole recorded pose history, Q_int(q_i, p) is replaced by the model's
moment with every ligament's viscoelastic state integrated along the recording
(biomech.relaxation, the model's own state equation), averaged over the hold's settled samples as
the measurement is; the state then depends on p too and is differentiated with it. Without the
history the steady state is used (the data of a long-hold protocol, or points without a recording).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, SolverError

#: regularisation: prior relative standard deviation of each kind of parameter about its default
PRIOR_REL_STD = {"rest_length_m": 0.1, "A_N": 0.5, "B": 0.5}
#: the moment residual scale (N m) that balances the data against the prior
MOMENT_SIGMA_NM = 0.1
#: the foot-pose uncertainty of the robot's estimate (rad): the assessment's estimate from the
#: platform pose differed from the simulated foot's true joint angles by up to 0.16 deg at 20 deg
#: inversion (strap and platform compliance are not in the estimate); 0.2 deg covers it
POSE_SIGMA_RAD = math.radians(0.2)
#: identifiable: marginal relative std from the data alone below this
IDENTIFIABLE_REL_STD = 0.01
#: strain width of the ligaments' smooth slack/taut switch in the fit (AnkleModel.with_ligament_smoothing):
#: the exact law's kink stalls Ipopt's line search; residuals and statistics use the exact law
FIT_SMOOTHING = 1e-3
#: Ipopt's statuses of a solution (a stalled line search at a slack/taut kink ends "acceptable")
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

_MODEL_FIELD = ("rest_length_m", "A_N", "B")  # the ligament fields a passive assessment can inform


def model_param_name(name: str) -> str:
    """Check a user-facing parameter name ("ligaments.CFL.rest_length_m"); the model uses the same
    names (``AnkleModel.param_names``, biomech.parameters)."""
    parts = name.split(".")
    if len(parts) != 3 or parts[0] != "ligaments" or parts[2] not in _MODEL_FIELD:
        raise AnkleRehabError(f"parameter {name!r}: expected ligaments.NAME.FIELD with FIELD one of "
                              f"{sorted(_MODEL_FIELD)}")
    return name


def parameter_kind(name: str) -> str:
    return name.split(".")[-1]


def default_parameters(model, fields=("rest_length_m",)) -> tuple[str, ...]:
    """User-facing names of ``fields`` for every ligament of the model."""
    return tuple(f"ligaments.{lig}.{f}" for f in fields for lig in model.ligament_names)


@dataclass
class CalibrationResult:
    status: str
    names: tuple
    default: np.ndarray
    fitted: np.ndarray
    std: np.ndarray
    data_rel_std: np.ndarray
    identifiable: np.ndarray
    rms_residual_Nm: float
    rms_residual_default_Nm: float
    points: int
    p_fitted: np.ndarray
    fisher_condition: float
    iterations: int
    solve_time_s: float

    def as_dict(self) -> dict:
        return {
            "status": self.status,
            "rms_residual_Nm": self.rms_residual_Nm,
            "rms_residual_default_Nm": self.rms_residual_default_Nm,
            "points": self.points,
            "parameters": {n: {"default": float(d), "fitted": float(f), "std": float(s), "identifiable": bool(i),
                               "data_rel_std": float(r)}
                           for n, d, f, s, i, r in zip(self.names, self.default, self.fitted, self.std,
                                                       self.identifiable, self.data_rel_std)},
            "weights": {"moment_sigma_Nm": MOMENT_SIGMA_NM, "pose_sigma_deg": math.degrees(POSE_SIGMA_RAD),
                        "prior_rel_std": dict(PRIOR_REL_STD),
                        "identifiable_rel_std": IDENTIFIABLE_REL_STD},
            "fisher_condition": self.fisher_condition, "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
        }


#: block length (s) of the resampled pose history: well below the ligaments' ~1 s relaxation time
#: (tension within 0.03 N of a 3 ms integration on the simulated robot, tests/test_relaxation.py)
HISTORY_STEP_S = 0.015
#: the fixed point of the relaxation's moment (CalibrationProblem.solve): its last change (N m), at most
#: this many solves
CORRECTION_TOL_NM = 1e-3
CORRECTION_MAX_UPDATES = 6


@dataclass(frozen=True)
class PoseHistory:
    """A recording resampled for the calibration: block times ``t`` (s), block mean poses ``q``
    (n x 2 rad), and per quasi-static point the blocks its settled samples fall in, with weights
    (the fraction of the point's samples in each block)."""

    t: np.ndarray
    q: np.ndarray
    point_blocks: tuple
    point_weights: tuple

    @classmethod
    def from_recording(cls, t, q, hold, step: float = HISTORY_STEP_S) -> "PoseHistory":
        """From every sample of an assessment (t, estimated q, hold index: -1 while moving); the points
        are the holds in increasing index (robot_interface.assessment.quasi_static_points)."""
        from biomech.relaxation import resample_history

        hold = np.asarray(hold).ravel()
        t = np.asarray(t, float).ravel()
        if t.size < 2 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(t)):
            raise AnkleRehabError("calibration history: sample times must be finite and increasing")
        t_b, q_b, block = resample_history(t, q, step)
        blocks, weights = [], []
        for h in np.unique(hold[hold >= 0]):
            b, counts = np.unique(block[hold == h], return_counts=True)
            blocks.append(b)
            weights.append(counts / counts.sum())
        return cls(t_b, q_b, tuple(blocks), tuple(weights))


class CalibrationProblem:
    """The residual of the quasi-static points as casadi expressions of the relative deviations x;
    ``history`` (a PoseHistory of the same points): the model's moments with the ligaments'
    viscoelastic state along the recording, else their steady state."""

    def __init__(self, model, q, Q_meas, parameters, history: PoseHistory | None = None):
        q = np.asarray(q, float).reshape(-1, 2)
        Q_meas = np.asarray(Q_meas, float).reshape(-1, 2)
        if q.shape[0] != Q_meas.shape[0] or q.shape[0] == 0:
            raise AnkleRehabError(f"calibration: need as many poses as moments (> 0), got {q.shape[0]}, {Q_meas.shape[0]}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(Q_meas))):
            raise AnkleRehabError("calibration: non-finite poses or moments")
        self.model, self.q, self.Q_meas = model, q, Q_meas
        self.names = tuple(parameters)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise AnkleRehabError(f"calibration: parameters must be distinct and non-empty, got {list(self.names)}")
        self.index = np.array([model.param_index(model_param_name(n)) for n in self.names], int)
        self.p0 = np.asarray(model.p_nominal, float)
        self.default = self.p0[self.index]
        self.prior = np.array([PRIOR_REL_STD[parameter_kind(n)] for n in self.names])
        n, k = len(self.names), q.shape[0]
        scale = np.zeros((self.p0.size, n))
        scale[self.index, np.arange(n)] = self.default
        # Q_int at one pose as an SX function of x only (the model's f_static inlined with p = p0 + S x,
        # so derivatives are taken with respect to the n fitted entries, not the whole p), mapped over the poses
        if history is not None and len(history.point_blocks) != k:
            raise AnkleRehabError(f"calibration: the history has {len(history.point_blocks)} holds, the data {k} points")
        self.history = history
        x = ca.SX.sym("x", n)
        c = ca.SX.sym("c", 2 * k)       # the relaxation's moment at the holds (N m), fixed during a solve
        self._scale = scale

        def residual(m):
            qs, xs = ca.SX.sym("q", 2), ca.SX.sym("x", n)
            g = ca.Function("Q_int_of_x", [qs, xs], [m.f_static(qs, ca.DM(self.p0) + ca.mtimes(ca.DM(scale), xs))[2]])
            return ca.vec(g.map(k)(ca.DM(q.T), ca.repmat(x, 1, k)) + ca.DM(Q_meas.T))   # N m, 2k, SX (inlined)

        # whitening C_i^-1/2 per pose (module docstring), at the defaults; moments in units of sigma_Q
        K = np.asarray(model.f_stiffness.map(k)(q.T, np.repeat(self.p0[:, None], k, axis=1))).reshape(2, k, 2)
        W = np.zeros((2 * k, 2 * k))
        for i in range(k):
            C = MOMENT_SIGMA_NM ** 2 * np.eye(2) + POSE_SIGMA_RAD ** 2 * K[:, i, :] @ K[:, i, :].T
            W[2 * i:2 * i + 2, 2 * i:2 * i + 2] = np.linalg.inv(np.linalg.cholesky(C))
        self.whitening = W
        self.x = x
        self.c = c
        smooth = model.with_ligament_smoothing(FIT_SMOOTHING)
        r_nlp, r = residual(smooth) + c, residual(model) + c            # the NLP's, the exact law's
        self.r = ca.mtimes(ca.DM(W), r_nlp)
        rw = ca.mtimes(ca.DM(W), r)
        self.f_residual = ca.Function("calibration_residual", [x, c], [r, rw, ca.jacobian(rw, x)], ["x", "c"],
                                      ["r", "r_whitened", "J"])
        self.f_correction = None if history is None else self._relaxation_correction(smooth, history)

    def correction(self, x) -> np.ndarray:
        """The relaxation's moment at the holds (2k, N m) at deviations x; zeros without a history."""
        if self.f_correction is None:
            return np.zeros(2 * self.q.shape[0])
        return np.asarray(self.f_correction(np.asarray(x, float))).ravel()

    def _relaxation_correction(self, smooth, history: PoseHistory):
        """The moment of the ligaments' excess over their steady state at the holds (module
        docstring), averaged over each hold's blocks as the measurement is: R(q_b)^T excess_b, an
        expression of x (the smoothed law's, like the NLP's). The path lengths and moment arms are
        the defaults': the fitted rest lengths and stiffnesses do not move the paths. Returns the
        casadi Function x -> correction (2k)."""
        from anklecore.compiled import compiled_function
        from biomech.relaxation import CHUNK_STEPS, relaxation_excess_chunk

        m, n_lig = self.model, self.model.n_lig
        nb = history.t.size
        n_pad = -(-nb // CHUNK_STEPS) * CHUNK_STEPS      # padded with the last pose: nothing before changes
        q_b = np.vstack([history.q, np.repeat(history.q[-1:], n_pad - nb, axis=0)])
        h = np.diff(history.t, prepend=history.t[0] - (history.t[1] - history.t[0]))
        h = np.r_[h, np.full(n_pad - nb, h[-1])]
        P0 = np.repeat(self.p0[:, None], n_pad, axis=1)
        L = np.asarray(m.f_lengths.map(n_pad)(q_b.T, P0)[0])
        L_prev = np.hstack([L[:, :1], L[:, :-1]])
        xs = ca.SX.sym("x", self.x.size1())
        p_of_x = ca.Function("p_of_x", [xs], [ca.DM(self.p0) + ca.mtimes(ca.DM(self._scale), xs)])
        chunk = compiled_function(relaxation_excess_chunk(smooth, p_of_x))
        x = ca.MX.sym("x", self.x.size1())
        d2, pieces = ca.DM.zeros(n_lig), []
        for c in range(0, n_pad, CHUNK_STEPS):
            part = slice(c, c + CHUNK_STEPS)
            d2, e = chunk(ca.DM(L_prev[:, part]), ca.DM(L[:, part]), ca.DM(h[part]).T, d2, x)
            pieces.append(e)
        E = ca.horzcat(*pieces)                                            # n_lig x n_pad, MX
        at = np.concatenate(history.point_blocks)
        R = np.asarray(m.f_moment_arms.map(at.size)(q_b[at].T, P0[:, :at.size])[0]).reshape(n_lig, at.size, 2)
        # rows: the 2 k residuals; columns: vec(E[:, at]) (column-major: ligament fastest)
        Mmap = np.zeros((2 * len(history.point_blocks), n_lig * at.size))
        col = 0
        for i, w in enumerate(history.point_weights):
            for wb in w:
                Mmap[2 * i:2 * i + 2, col * n_lig:(col + 1) * n_lig] = wb * R[:, col, :].T
                col += 1
        return ca.Function("relaxation_correction", [x], [ca.mtimes(ca.DM(Mmap), ca.vec(E[:, [int(b) for b in at]]))])

    def p_of(self, x) -> np.ndarray:
        p = self.p0.copy()
        p[self.index] = self.default * (1.0 + np.asarray(x, float))
        return p

    def solve(self, x0=None, max_iter: int = 200) -> CalibrationResult:
        """Ipopt on the MAP problem. With a history, the relaxation's moment c(x) (a few per cent of
        the moments, weakly dependent on x) is held fixed during a solve and updated from its
        solution, until it changes by less than ``CORRECTION_TOL_NM`` (a fixed point: the returned
        x fits the data with the relaxation at x itself; the statistics take c as given)."""
        n = len(self.names)
        x, r, c = self.x, self.r, self.c
        f = 0.5 * ca.sumsqr(r) + 0.5 * ca.sumsqr(x / ca.DM(self.prior))
        # rest lengths and stiffnesses stay physical: within +-50 % (rest lengths), x > -0.9
        lbx = np.where([parameter_kind(nm) == "rest_length_m" for nm in self.names], -0.5, -0.9)
        ubx = np.where([parameter_kind(nm) == "rest_length_m" for nm in self.names], 0.5, 9.0)
        # Hessian: the Gauss-Newton one of the exact residual Jacobian (positive definite with the
        # prior); the ligament law's slack/taut switch makes the second-derivative term jump
        J = ca.jacobian(r, x)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", 0)
        H = lam_f * (ca.mtimes(J.T, J) + ca.diag(ca.DM(1.0 / self.prior ** 2)))
        hess = ca.Function("hess_lag", [x, c, lam_f, lam_g], [ca.triu(H)], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        solver = ca.nlpsol("calibration", "ipopt", {"x": x, "p": c, "f": f},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "hess_lag": hess,
                            "ipopt.max_iter": int(max_iter), "ipopt.tol": 1e-9,
                            # a pose where a ligament sits at its slack/taut kink stalls the line search
                            # once the objective no longer changes: accept that point
                            "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_iter": 3,
                            "ipopt.acceptable_obj_change_tol": 1e-9})
        t0 = time.perf_counter()
        xs = np.zeros(n) if x0 is None else np.asarray(x0, float)
        corr, iterations = self.correction(xs), 0
        for _ in range(CORRECTION_MAX_UPDATES):
            sol = solver(x0=xs, p=corr, lbx=lbx, ubx=ubx)
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
            if stats.get("return_status") not in SOLVED:
                raise SolverError(f"calibration: Ipopt did not converge ({stats.get('return_status')})")
            xs = np.asarray(sol["x"]).ravel()
            new = self.correction(xs)
            change, corr = float(np.max(np.abs(new - corr), initial=0.0)), new
            if change < CORRECTION_TOL_NM:
                break
        else:
            raise SolverError(f"calibration: the ligaments' relaxation moment did not settle in {CORRECTION_MAX_UPDATES} "
                              f"solves (last change {change:.3g} N m): the recording's holds and motion do not fit "
                              "one tissue; if its holds were at steady state, calibrate with --steady-state")
        elapsed = time.perf_counter() - t0
        res, res_w, J = (np.asarray(v) for v in self.f_residual(xs, corr))
        res, res_w = res.ravel(), res_w.ravel()
        res0 = np.asarray(self.f_residual(np.zeros(n), self.correction(np.zeros(n)))[0]).ravel()
        m = res.size
        s2 = float(res_w @ res_w) / max(m - n, 1)
        s2 = max(s2, 1e-12)
        F = J.T @ J / s2                                           # Fisher information in x
        w, V = np.linalg.eigh(F)
        keep = w > 1e-12 * max(float(np.max(w)), 1e-300)
        F_pinv = (V[:, keep] / w[keep]) @ V[:, keep].T
        data_var = np.diag(F_pinv).copy()
        unseen = (np.abs(V[:, ~keep]) > 1e-6).any(axis=1)     # a part of it in a direction without data
        data_var[unseen] = np.inf
        data_rel_std = np.sqrt(data_var)
        post = np.linalg.inv(F + np.diag(1.0 / self.prior ** 2))
        std = np.sqrt(np.diag(post)) * np.abs(self.default)
        cond = float(np.max(w) / max(float(np.min(w)), 1e-300)) if w.size else math.nan
        return CalibrationResult(
            status=str(stats.get("return_status")), names=self.names, default=self.default.copy(),
            fitted=self.default * (1.0 + xs), std=std, data_rel_std=data_rel_std,
            identifiable=data_rel_std < IDENTIFIABLE_REL_STD,
            rms_residual_Nm=float(np.sqrt(np.mean(res ** 2))), rms_residual_default_Nm=float(np.sqrt(np.mean(res0 ** 2))),
            points=int(self.q.shape[0]), p_fitted=self.p_of(xs), fisher_condition=cond,
            iterations=iterations, solve_time_s=elapsed)


def calibrate(model, q, Q_meas, parameters=None, history: PoseHistory | None = None) -> CalibrationResult:
    """Fit ``parameters`` (user-facing names; default: every ligament's rest length) to the
    quasi-static points (q: n x 2 rad, Q_meas: n x 2 N m, the joint moments the robot applied);
    ``history``: the recording the points come from (the ligaments' relaxation along it is modelled)."""
    return CalibrationProblem(model, q, Q_meas, parameters or default_parameters(model), history).solve()


def holding_moments(model, q, p=None) -> np.ndarray:
    """The joint moments (n x 2, N m) that hold the relaxed foot at poses q: -Q_int(q, p)."""
    q = np.atleast_2d(np.asarray(q, float))
    p = model.p_nominal if p is None else np.asarray(p, float)
    n = q.shape[0]
    return -np.asarray(model.f_static.map(n)(q.T, np.repeat(p[:, None], n, axis=1))[2]).T


def personal_model_yaml(result: CalibrationResult, source: str, date: str | None = None, base=None,
                        knee_deg: float | None = None) -> str:
    """The fitted parameters in the model-file form ``ligaments: {NAME: {FIELD: value}}`` with a
    provenance header (source data, date, residual). ``base``: the model file the calibration started
    from (``ModelOverrides``): its values are carried over (the fitted ones win), so the personal file
    alone reproduces the model; ``knee_deg``: the knee angle of the assessment (a model file key)."""
    import datetime

    date = date or datetime.date.today().isoformat()
    lines = ["# anklerehab personal model parameters (anklerehab calibrate)",
             f"# source: {source}",
             f"# date: {date}",
             f"# rms fit residual: {result.rms_residual_Nm:.4g} N m over {result.points} quasi-static poses "
             f"(defaults: {result.rms_residual_default_Nm:.4g} N m); solver: Ipopt, {result.status}",
             "# identifiable = determined by the data (relative std from the data alone < "
             f"{IDENTIFIABLE_REL_STD:g}); others stay near their defaults (regularised)"]
    fitted = {n: (v, f"# std {s:.3g}, {'identifiable' if ok else 'NOT identifiable'}")
              for n, v, s, ok in zip(result.names, result.fitted, result.std, result.identifiable)}
    values = {n: (v, "# from " + (getattr(base, "path", "") or "the base model file"))
              for n, v, _ in (getattr(base, "items", ()) or ()) if n not in fitted}
    if knee_deg is not None:
        values["knee_deg"] = (float(knee_deg), "# the knee angle of the assessment")
    values.update(fitted)
    tree: dict = {}
    for name, entry in values.items():
        node = tree
        *groups, leaf = name.split(".")
        for g in groups:
            node = node.setdefault(g, {})
        node[leaf] = entry

    def emit(node, indent):
        for key, val in node.items():
            if isinstance(val, dict):
                lines.append(f"{'  ' * indent}{key}:")
                emit(val, indent + 1)
            else:
                v, comment = val
                text = "[" + ", ".join(f"{x:.8g}" for x in v) + "]" if isinstance(v, (tuple, list)) else f"{v:.8g}"
                lines.append(f"{'  ' * indent}{key}: {text}  {comment}")
    emit(tree, 0)
    subject = getattr(base, "subject", "")
    if subject:  # an imported subject's anatomy (geometry.subject; its mesh paths absolute)
        import json

        import yaml

        lines.append("# the subject's anatomy and attachments, from " + (getattr(base, "path", "") or "the base model file"))
        lines.append(yaml.safe_dump({"subject": json.loads(subject)}, sort_keys=False, default_flow_style=None,
                                    width=110).rstrip("\n"))
    return "\n".join(lines) + "\n"
