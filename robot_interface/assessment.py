"""Passive range-of-motion assessment on the robot: the data for personalising the ankle model.

The patient is relaxed (no voluntary effort). The executor (:mod:`robot_interface.executor`, passive
mode, impedance control, inside the safety layer) moves the foot slowly from neutral along each
assessment direction in joint space (plantarflexion, dorsiflexion, inversion, eversion and the four
combined directions) as a staircase of steps with holds, so that at the end of every hold the
measured interaction is the holding moment of the passive ankle at that pose (quasi-static: the
ligaments' viscoelastic relaxation, time constant ~1 s in data/attachments.yaml, has decayed for
``hold_s``). A direction ends -- and the reference turns back along a return ramp to neutral -- at
the first of

* ``moment``: the holding moment about a joint axis (estimated from the load cells) above
  ``moment_limit_Nm``;
* ``tension``: a ligament tension of the robot's model at the estimated joint angles above
  ``tension_limit_N``;
* ``range``: the end of the direction's range (the model's joint range less ``range_margin``).

These stops are the assessment's own, well inside the safety envelope (the executor refuses the
whole motion before anything moves if any of it is outside, and a safety stop would end the run).

What the robot measures (and :func:`write_assessment_csv` records per control period): the platform
orientation from the forward kinematics of the actuator lengths, the joint angles estimated from it
by the model's foot kinematics (least squares, as the executor's ligament-tension estimate), and the
wrench the platform applies to the foot about the robot's centre of rotation in G axes, from the
load cells: M = E(theta)^-T tau_int (tau_int = J^T F - G, thesis (8.42), is the moment about the
Euler axes; omega = E theta_dot) and F = sum F_i u_i + the platform's weight (EE and distal link
masses). :func:`joint_moments` maps that wrench to generalised joint moments with the model's wrench
map (Q_ext = G(q) w, w = [F; M about x_E]); at a quasi-static pose Q_ext = -Q_int(q, p).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field

import numpy as np

from anklecore.errors import AnkleRehabError, require_finite
from robot_interface.foot_pose import foot_pose_and_wrench

#: assessment directions: unit vectors in (theta_a, theta_s), plantarflexion and inversion positive
_S = 1.0 / math.sqrt(2.0)
DIRECTIONS = {
    "PF": (1.0, 0.0), "DF": (-1.0, 0.0), "INV": (0.0, 1.0), "EV": (0.0, -1.0),
    "PF_INV": (_S, _S), "PF_EV": (_S, -_S), "DF_INV": (-_S, _S), "DF_EV": (-_S, -_S),
}
STOP_REASONS = ("moment", "tension", "range")
#: kept clear of each stroke end beyond the safety margin: the moment capacity falls near the ends
STROKE_RESERVE_M = 0.004

CSV_COLUMNS = ("time_s", "theta_x_rad", "theta_y_rad", "theta_z_rad", "theta_a_rad", "theta_s_rad",
               "F_x_N", "F_y_N", "F_z_N", "M_x_Nm", "M_y_Nm", "M_z_Nm", "direction", "hold")


@dataclass(frozen=True)
class AssessmentSettings:
    """The assessment motion and its stop limits (SI, radians)."""

    directions: tuple = tuple(DIRECTIONS)
    step: float = math.radians(4.0)           # joint-space amplitude added per step
    ramp_s: float = 0.6                       # time of one step (cosine profile)
    hold_s: float = 1.5                       # hold after each step
    settled_fraction: float = 0.3             # the last fraction of a hold is the quasi-static sample
    return_speed: float = math.radians(20.0)  # rad/s, peak speed of the ramp back to neutral
    rest_s: float = 0.5                       # at neutral between directions
    moment_limit_Nm: float = 15.0             # joint moment that ends a direction
    # model ligament tension (steady state) that ends a direction: below the safety layer's enforced
    # 475 N (the model's 500 N force cap less executor.TENSION_ESTIMATE_MARGIN_N), with ~10 % room for a
    # step's viscoelastic overshoot, which the safety layer's estimate includes (476 N seen at a 500 N stop)
    tension_limit_N: float = 425.0
    range_margin: float = math.radians(3.0)   # inside the model's joint range
    stiffness: float = 100.0                  # N m/rad, the robot's impedance (isotropic)
    damping: float = 3.0                      # N m s/rad
    tracking_error_max: float = math.radians(10.0)   # the safety layer's tracking limit here
    moment_filter_s: float = 0.05             # low-pass of the stop moment (load-cell noise)
    strap_stiffness: float | None = None      # N m/rad, the foot plate's strap twist (None: rigid)
    strap_translational_stiffness: float | None = None   # N/m, the strap's translation (None: rigid)

    def __post_init__(self):
        unknown = [d for d in self.directions if d not in DIRECTIONS]
        if unknown or not self.directions:
            raise AnkleRehabError(f"assessment directions {list(self.directions)}: allowed {list(DIRECTIONS)}")
        require_finite("assessment step", self.step, low=math.radians(0.5), high=math.radians(10.0), unit=" rad")
        require_finite("assessment ramp_s", self.ramp_s, low=0.05, high=10.0, unit=" s")
        require_finite("assessment hold_s", self.hold_s, low=0.1, high=30.0, unit=" s")
        require_finite("assessment settled_fraction", self.settled_fraction, low=0.05, high=1.0)
        require_finite("assessment return_speed", self.return_speed, low=0.01, high=1.0, unit=" rad/s")
        require_finite("assessment moment_limit_Nm", self.moment_limit_Nm, low=0.5, high=35.0, unit=" N m")
        require_finite("assessment tension_limit_N", self.tension_limit_N, low=1.0, high=2000.0, unit=" N")
        require_finite("assessment range_margin", self.range_margin, low=0.0, high=0.3, unit=" rad")
        require_finite("assessment stiffness", self.stiffness, low=1.0, high=1000.0, unit=" N m/rad")


#: a short assessment: the four single-joint directions, 5 deg steps, 1.2 s holds (about a third of
#: the full one's motion; used by ``anklerehab run``'s round trip and the tests)
SHORT_ASSESSMENT = AssessmentSettings(directions=("PF", "DF", "INV", "EV"), step=math.radians(5.0), ramp_s=0.5,
                                      hold_s=1.2)


@dataclass
class AssessmentPath:
    """The joint-space motion of the whole assessment, sampled at the control period, and per
    sample its direction, hold and path parameter (for the turn back)."""

    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    direction: np.ndarray      # index into names, per sample
    hold: np.ndarray           # global hold index of a settled hold sample, else -1
    s: np.ndarray              # amplitude along the direction (rad)
    outward: np.ndarray        # bool: on the outward staircase
    names: tuple
    s_max: np.ndarray          # per direction: range end (rad)
    return_start: np.ndarray   # per direction: first sample of its return ramp
    return_end: np.ndarray     # per direction: one past its last return sample


def _range_end(u, lo, hi, margin) -> float:
    """Largest s with s u inside [lo + margin, hi - margin]."""
    s = math.inf
    for j in range(2):
        if u[j] > 1e-12:
            s = min(s, (hi[j] - margin) / u[j])
        elif u[j] < -1e-12:
            s = min(s, (lo[j] + margin) / u[j])
    return max(s, 0.0)


def _workspace_end(u, s_end, model, platform, limits, margin) -> float:
    """The largest amplitude along u (up to s_end) whose poses keep every actuator inside its
    stroke (less the safety margin) and the orientation inside the safety range, less ``margin``."""
    from biomech.kinematics import FootKinematics

    s = np.linspace(0.0, s_end, max(2, int(math.degrees(s_end) * 4) + 1))
    e, _ = FootKinematics.from_model(model)(s[:, None] * np.asarray(u)[None, :], np.zeros((s.size, 2)))
    L = platform.evaluate_batch(e)["l"]
    m = limits.stroke_margin + STROKE_RESERVE_M
    ok = (np.all(L >= limits.length_min + m, axis=1) & np.all(L <= limits.length_max - m, axis=1)
          & np.all(e >= limits.theta_min, axis=1) & np.all(e <= limits.theta_max, axis=1))
    bad = np.flatnonzero(~ok)
    last = s[-1] if bad.size == 0 else s[max(bad[0] - 1, 0)] - margin
    return max(float(last), 0.0)


def assessment_path(model, settings: AssessmentSettings = AssessmentSettings(), period: float = 0.003,
                    platform=None, limits=None) -> AssessmentPath:
    """Staircase out along each direction (steps of ``step``, cosine ramps, holds), a cosine ramp
    back to neutral and a rest there. A direction's range ends ``range_margin`` inside the model's
    joint range and, with a ``platform`` (and its safety ``limits``), inside the actuator strokes."""
    st = settings
    lo, hi = np.asarray(model.q_lower, float), np.asarray(model.q_upper, float)
    if platform is not None and limits is None:
        from robot_interface.safety import SafetyLimits
        limits = SafetyLimits.from_platform(platform.geometry)
    q_rows, s_rows, dir_rows, hold_rows, out_rows = [], [], [], [], []
    s_max, r_start, r_end = [], [], []
    n_ramp, n_hold = max(2, round(st.ramp_s / period)), max(2, round(st.hold_s / period))
    n_settled = max(1, round(st.settled_fraction * n_hold))
    hold_id = 0
    count = 0

    def add(s_vals, d, hold, outward):
        nonlocal count
        s_rows.append(s_vals); dir_rows.append(np.full(s_vals.size, d)); out_rows.append(np.full(s_vals.size, outward))
        hold_rows.append(hold); count += s_vals.size

    for d, name in enumerate(st.directions):
        u = np.asarray(DIRECTIONS[name])
        smax = _range_end(u, lo, hi, st.range_margin)
        if platform is not None:
            smax = _workspace_end(u, smax, model, platform, limits, st.range_margin)
        s_max.append(smax)
        levels = list(np.arange(st.step, smax, st.step)) + [smax]
        s_prev = 0.0
        for s_next in levels:
            x = (np.arange(1, n_ramp + 1)) / n_ramp
            add(s_prev + (s_next - s_prev) * (0.5 - 0.5 * np.cos(np.pi * x)), d, np.full(n_ramp, -1), True)
            h = np.full(n_hold, -1)
            h[-n_settled:] = hold_id
            hold_id += 1
            add(np.full(n_hold, s_next), d, h, True)
            s_prev = s_next
        r_start.append(count)
        # cosine ramp (smooth for the plan's rate check) with peak speed return_speed
        n_back = max(2, math.ceil(0.5 * math.pi * smax / (st.return_speed * period)))
        x = np.arange(1, n_back + 1) / n_back
        add(smax * (0.5 + 0.5 * np.cos(np.pi * x)), d, np.full(n_back, -1), False)
        r_end.append(count)
        n_rest = max(2, round(st.rest_s / period))
        add(np.zeros(n_rest), d, np.full(n_rest, -1), False)
    s = np.concatenate(s_rows)
    direction = np.concatenate(dir_rows)
    U = np.array([DIRECTIONS[n] for n in st.directions])[direction]
    q = s[:, None] * U
    t = np.arange(s.size) * period
    qdot = np.gradient(q, t, axis=0)
    # one rest sample at the very start so the plan begins at rest at neutral
    t = np.concatenate([[0.0], t + period]); q = np.vstack([[0.0, 0.0], q]); qdot = np.vstack([[0.0, 0.0], qdot])
    return AssessmentPath(t, q, qdot, np.concatenate([[direction[0]], direction]),
                          np.concatenate([[-1], np.concatenate(hold_rows)]), np.concatenate([[0.0], s]),
                          np.concatenate([[False], np.concatenate(out_rows)]), tuple(st.directions),
                          np.asarray(s_max), np.asarray(r_start) + 1, np.asarray(r_end) + 1)


def assessment_plan(path: AssessmentPath, model, platform, settings: AssessmentSettings, period: float) -> dict:
    """The path as an exercise plan (plans.format) for the executor."""
    from plans.format import build_plan, impedance_schedule

    return build_plan(path.t, path.q, path.qdot, model=model, platform=platform,
                      exercise={"kind": "passive_rom_assessment", "directions": list(path.names)},
                      limits={}, weights={}, solver={"name": "none (assessment staircase)"},
                      control_period_s=period,
                      impedance=impedance_schedule([path.t[0], path.t[-1]], settings.stiffness, settings.damping))


def joint_moment_expression(model, q, wrench_c):
    """Generalised joint moments of a wrench [F; M about the centre]: G(q) [F; M + (c - x_E(q)) x F],
    c the origin of G (the robot's nominal centre); casadi expressions of the model's Functions."""
    import casadi as ca

    x_E = model.f_interaction_point(q)
    F, M = wrench_c[0:3], wrench_c[3:6]
    return ca.mtimes(model.f_wrench_map(q), ca.vertcat(F, M + ca.cross(-x_E, F)))


def joint_moments(model, q, wrench_c) -> np.ndarray:
    """:func:`joint_moment_expression` at poses q (n x 2) for wrenches (n x 6), numbers."""
    import casadi as ca

    q = np.atleast_2d(np.asarray(q, float))
    W = np.atleast_2d(np.asarray(wrench_c, float))
    qs, ws = ca.SX.sym("q", 2), ca.SX.sym("w", 6)
    f = ca.Function("joint_moments", [qs, ws], [joint_moment_expression(model, qs, ws)])
    return np.asarray(f.map(q.shape[0])(q.T, W.T)).T


def measurement_function(model, platform, dynamics, gn_steps: int = 3, strap_stiffness: float | None = None,
                         strap_translational_stiffness: float | None = None):
    """One casadi Function for the assessment's per-period estimate: (theta, load-cell forces,
    tau_int, q guess, actuator lengths) -> (wrench on the foot about the centre, q, joint moments of
    the wrench, the model's ligament tensions at q with its nominal parameters).

    q and the wrench: robot_interface.foot_pose.foot_pose_and_wrench (the executor's estimate too) about the robot's
    nominal centre: the foot's rotation AND translation, the strap's twist and translation under the
    measured wrench, the platform's inverse kinematics of that pose, matched to the measured actuator
    lengths. The pure rotation about the centre that the forward kinematics assumes (theta) puts the
    foot's translation into the angles: 0.4-0.6 deg of subtalar angle at 10-22 deg inversion, which
    near the range end (2-3 N m/deg) is a moment error of over 1 N m."""
    import casadi as ca

    n = platform.geometry.n_links
    th, F, tau, q0 = ca.SX.sym("theta", 3), ca.SX.sym("F", n), ca.SX.sym("tau", 3), ca.SX.sym("q0", 2)
    lengths = ca.SX.sym("lengths", n)
    w, q = foot_pose_and_wrench(model, platform, dynamics, th, F, tau, q0, lengths, ca.DM(platform.geometry.centre),
                                gn_steps, strap_stiffness, strap_translational_stiffness)
    t_lig = model.f_static(q, ca.DM(model.p_nominal))[0]
    return ca.Function("assessment_measurement", [th, F, tau, q0, lengths],
                       [w, q, joint_moment_expression(model, q, w), t_lig],
                       ["theta", "F", "tau_int", "q_guess", "lengths"], ["wrench", "q", "Q", "t_lig"])


@dataclass
class DirectionResult:
    name: str
    reason: str | None = None          # "moment" | "tension" | "range" (None: not reached)
    q_stop: tuple = (math.nan, math.nan)
    moment_Nm: tuple = (math.nan, math.nan)
    tension_N: float = math.nan
    ligament: str | None = None
    t_stop: float = math.nan
    holds: int = 0

    def as_dict(self) -> dict:
        return {"stopped_by": self.reason, "stop_pose_deg": {"theta_a": math.degrees(self.q_stop[0]),
                                                             "theta_s": math.degrees(self.q_stop[1])},
                "moment_reached_Nm": {"ankle": self.moment_Nm[0], "subtalar": self.moment_Nm[1]},
                "max_model_tension_N": self.tension_N, "max_tension_ligament": self.ligament,
                "time_s": self.t_stop, "quasi_static_holds": self.holds}


class AssessmentMonitor:
    """The executor's ``monitor``: every period it estimates q and the joint moments from the
    measurements, records them, and turns the reference back (returns the sample of the return
    ramp at the same amplitude) at the first stop condition of the current direction."""

    def __init__(self, path: AssessmentPath, model, platform, dynamics, settings: AssessmentSettings, period: float):
        self.path, self.model, self.settings = path, model, settings
        self.f = measurement_function(model, platform, dynamics, strap_stiffness=settings.strap_stiffness,
                                      strap_translational_stiffness=settings.strap_translational_stiffness)
        self._q = None
        self.results = [DirectionResult(n) for n in path.names]
        self._alpha = math.exp(-period / settings.moment_filter_s)
        self._Q = None
        self.rows: list = []
        self._holds = [set() for _ in path.names]

    def __call__(self, k, t, theta, tau_int, m):
        p = self.path
        d = int(p.direction[k])
        if theta is None or tau_int is None or not np.all(np.isfinite(m.forces)):
            self.rows.append(None)
            return None
        w, q, Q, t_lig = (np.asarray(v).ravel() for v in self.f(theta, m.forces, tau_int,
                                                                 p.q[k] if self._q is None else self._q, m.lengths))
        self._q = q
        self._Q = Q if self._Q is None else self._alpha * self._Q + (1 - self._alpha) * Q
        hold = int(p.hold[k])
        self.rows.append((t, *theta, *q, *w, d, hold))
        res = self.results[d]
        if hold >= 0:
            self._holds[d].add(hold)
            res.holds = len(self._holds[d])
        if not p.outward[k] or res.reason is not None:
            return None
        reason = None
        if np.max(np.abs(self._Q)) > self.settings.moment_limit_Nm:
            reason = "moment"
        elif t_lig.size and np.max(t_lig) > self.settings.tension_limit_N:
            reason = "tension"
        elif p.s[k] >= p.s_max[d] - 1e-12 and k + 1 < p.t.size and not p.outward[k + 1]:
            reason = "range"
        if reason is None:
            return None
        j = int(np.argmax(t_lig)) if t_lig.size else 0
        self.results[d] = DirectionResult(p.names[d], reason, tuple(q), tuple(self._Q.tolist()),
                                          float(t_lig[j]) if t_lig.size else math.nan,
                                          self.model.ligament_names[j] if t_lig.size else None, float(t), res.holds)
        # continue on the return ramp at the same amplitude
        a, b = int(p.return_start[d]), int(p.return_end[d])
        return a + int(np.argmin(np.abs(p.s[a:b] - p.s[k])))


@dataclass
class AssessmentResult:
    data: np.ndarray                  # rows of CSV_COLUMNS (direction, hold as numbers)
    directions: list
    execution: dict                   # the executor's summary
    names: tuple
    log: dict = field(repr=False, default_factory=dict)

    def summary(self) -> dict:
        return {"directions": {r.name: r.as_dict() for r in self.directions},
                "samples": int(self.data.shape[0]),
                "quasi_static_holds": int(len(set(self.data[self.data[:, -1] >= 0, -1].tolist()))),
                "safety_events": self.execution["safety_events"], "completed": self.execution["completed"],
                "stopped_by_safety": self.execution["stopped"]}


def run_assessment(driver, platform, dynamics, model, settings: AssessmentSettings = AssessmentSettings(),
                   period: float = 0.003, plan: dict | None = None, path: AssessmentPath | None = None) -> AssessmentResult:
    """Run the assessment on ``driver`` (robot_interface.driver.Driver); ``model``: the robot's
    (controller's) ankle model, for the path, the joint-angle estimate and the tension limit."""
    from robot_interface.executor import ExecutionSettings, execute
    from robot_interface.safety import SafetyLimits

    # the assessment's own tension stop (tension_limit_N, model steady state) comes before the safety
    # layer's ligament limit (the model's force cap less the estimate margin, on its viscoelastic estimate)
    limits = SafetyLimits.from_platform(platform.geometry, tracking_error_max=settings.tracking_error_max)
    path = path or assessment_path(model, settings, period, platform, limits)
    plan = plan or assessment_plan(path, model, platform, settings, period)
    mon = AssessmentMonitor(path, model, platform, dynamics, settings, period)
    res = execute(plan, driver, platform, dynamics, ExecutionSettings(controller="impedance", mode="passive"),
                  limits=limits, model=model, monitor=mon)
    rows = np.array([r for r in mon.rows if r is not None], float).reshape(-1, len(CSV_COLUMNS))
    return AssessmentResult(rows, mon.results, res.summary(), path.names, res.log)


def write_assessment_csv(path, result: AssessmentResult) -> None:
    """The recording, atomically: one row per control period, units in the headers; ``direction``
    by name, ``hold`` the index of a quasi-static hold sample (-1 while moving)."""
    from anklecore.io import atomic_write

    with atomic_write(path, "w") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for r in result.data:
            w.writerow([f"{v:.6f}" if i == 0 else f"{v:.9g}" for i, v in enumerate(r[:-2])]
                       + [result.names[int(r[-2])], int(r[-1])])


def read_assessment_csv(path) -> dict:
    """The recording as arrays: ``time_s`` (n,), ``theta`` (n, 3), ``q`` (n, 2), ``wrench`` (n, 6),
    ``direction`` (n,) names, ``hold`` (n,) ints. Bad files raise DataFileError naming the row/field."""
    from anklecore.errors import DataFileError

    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DataFileError(f"{path}: cannot read ({exc.strerror})") from None
    if not rows or tuple(rows[0]) != CSV_COLUMNS:
        raise DataFileError(f"{path}: header must be {','.join(CSV_COLUMNS)}")
    body = rows[1:]
    if not body:
        raise DataFileError(f"{path}: no data rows")
    num = np.empty((len(body), 12))
    names, hold = [], np.empty(len(body), int)
    for i, r in enumerate(body):
        if len(r) != len(CSV_COLUMNS):
            raise DataFileError(f"{path}: row {i + 2} has {len(r)} fields, expected {len(CSV_COLUMNS)}")
        try:
            num[i] = [float(v) for v in r[:12]]
            hold[i] = int(r[13])
        except ValueError:
            raise DataFileError(f"{path}: row {i + 2}: a field is not a number") from None
        names.append(r[12])
    if not np.all(np.isfinite(num)):
        raise DataFileError(f"{path}: non-finite values")
    return {"time_s": num[:, 0], "theta": num[:, 1:4], "q": num[:, 4:6], "wrench": num[:, 6:12],
            "direction": np.array(names), "hold": hold}


def quasi_static_points(data: dict) -> dict:
    """One point per hold: mean pose q (k, 2), mean joint... wrench (k, 6), its sample standard
    error (k, 6), the direction of each hold, and the sample count."""
    hold = data["hold"]
    ids = np.unique(hold[hold >= 0])
    q, W, se, dirs, n = [], [], [], [], []
    for h in ids:
        sel = hold == h
        q.append(data["q"][sel].mean(axis=0)); W.append(data["wrench"][sel].mean(axis=0))
        se.append(data["wrench"][sel].std(axis=0) / math.sqrt(max(sel.sum(), 1)))
        dirs.append(data["direction"][sel][0]); n.append(int(sel.sum()))
    return {"q": np.array(q).reshape(-1, 2), "wrench": np.array(W).reshape(-1, 6), "wrench_se": np.array(se).reshape(-1, 6),
            "direction": np.array(dirs), "samples": np.array(n)}
