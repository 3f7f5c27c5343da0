"""The plan executor: an exported exercise plan carried out on a robot through a :class:`Driver`.

1. :func:`check_envelope` checks the whole plan against the robot's envelope BEFORE anything moves:
   timing (finite, strictly increasing times every control period, bounded duration), the
   impedance schedule (stiffness and damping symmetric, positive definite, within the bounds of
   :mod:`plans.format`, also as the mode scales them), orientation range, actuator stroke,
   singularity, orientation rate and actuator speed, and the actuator forces and moments the chosen
   mode needs (gravity, vertical force, the impedance at the largest allowed tracking error)
   against the force limit and the moment capacity at every pose; :func:`check_plan_limits`
   refuses a plan made under limits wider than the platform's or the model's. A plan outside
   raises :class:`PlanOutsideEnvelope` (an AnkleRehabError) naming the sample or field, the
   quantity, its value and the allowed range.
2. :func:`execute` runs the plan at the plan's control period: read sensors, safety checks,
   controller (``impedance`` | ``variable`` | ``adaptive`` | ``ilic``) in an exercise mode
   (``passive`` | ``assisted`` | ``active`` | ``resistive``), command limiting, write; a violation
   starts the safe stop of :mod:`robot_interface.safety`. Every signal is logged. With a model, the
   ligament tensions are estimated every period (robot_interface.foot_pose.LigamentTensionObserver:
   the foot pose from the lengths, the wrench, the strap and the centre in use, the model's
   viscoelastic ligaments along it) and held below the limit less :data:`TENSION_ESTIMATE_MARGIN_N`;
   in simulation the summary reports the estimate's error against the true tensions.

Exercise modes (thesis 1.1 / 3.1: "passive ROM exercises involve the robot guiding the user's foot
... when the foot remains relaxed; active-assist ROM exercises require the robot to cooperate with
the user ..., providing assistance on an as-needed basis, while active ROM exercises hand full
control of the foot motion to the user, with the robot providing minimal interaction moments; ...
strength training: a constant level of resistance or resistance that grows with displacement"):

* ``passive``: the robot moves the (relaxed) foot along the plan with the plan's impedance;
* ``assisted``: the patient's own effort is supplemented by the Ch 10 assist-as-needed component --
  the adaptive feed-forward moment (10.3) on a normalised RBF grid, which grows only where the
  patient lags the plan and decays (forgetting tau) where they do not, and the work-based stiffness
  adaptation (10.8)-(10.10), which softens the robot along the motion when the patient leads -- on
  half the plan's stiffness;
* ``active``: the robot is transparent (no stiffness; a little damping, gravity and vertical force
  compensated) and only guards limits: virtual walls (``guard_stiffness``) ``guard_margin`` beyond
  the plan's range on every axis, and the safety layer; the patient drives (the plan is their target);
* ``resistive``: the robot is a spring-damper about the plan's start pose (``resistive_scale`` x the
  plan's stiffness, thesis 10.4: "the robot can be made to behave as a mechanical spring-damper unit
  which the user can work against"), with the same walls; the patient does the plan against it.

Repetitions (``iterations``): the exercise is repeated; a plan that does not end where it starts is
run there and back (the plan, then the plan reversed in time) so that every repetition starts from
the same pose -- the premise of iterative learning. ``ilic`` learns between repetitions with the
paper's link-side law (13) on a task-space moment, its actuator-side law (18) on the actuator force
commands, or both (``ilic_law``); the adaptive feed-forward carries over between repetitions.

Centre of rotation (thesis 8.4.2, ``estimate_centre``): from every new inclinometer sample the
pivot/yaw solution (8.58)-(8.59) feeds the RLS fit (8.60) of the fixed centre; once it is
excited, the controller's forward kinematics and Jacobian (8.61)-(8.63) move to the estimate
(rate limited, within ``centre_max_offset`` of the nominal centre).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from anklecore.errors import AnkleRehabError, ModelRangeError, SolverError
from plans.format import PLAN_DURATION_MAX_S, STIFFNESS_MAX_NM_PER_RAD, impedance_problem, timing_problem
from robot_interface.driver import Driver, Measurements
from robot_interface.ilic import impedance_error, learning_update, sliding_error
from robot_interface.impedance import ImpedanceController, ImpedanceParams
from robot_interface.platform import Platform, null_vector, pinv_left
from robot_interface.platform_analysis import moment_capacity_at
from robot_interface.platform_dynamics import PlatformDynamics
from robot_interface.safety import SENSOR_KINDS, SafeStop, SafetyLimits, SafetyMonitor

CONTROLLERS = ("impedance", "variable", "adaptive", "ilic")
MODES = ("passive", "assisted", "active", "resistive")


class PlanOutsideEnvelope(AnkleRehabError):
    """The plan cannot be executed on this robot; nothing has moved."""


@dataclass(frozen=True)
class ModeSettings:
    """Per exercise mode: scaling of the plan's impedance, what the robot's reference is, whether
    the tracking limit applies, the assist-as-needed component and the virtual walls."""

    stiffness_scale: float
    damping_scale: float
    reference: str            # "plan" | "start" (set point at the plan's first pose) | "none" (transparent)
    tracking_checked: bool
    assist: bool = False      # Ch 10 assistance adaptation on top of the controller
    guard: bool = False       # virtual walls beyond the plan's range


MODE_SETTINGS = {
    "passive": ModeSettings(1.0, 1.0, "plan", True),
    "assisted": ModeSettings(0.5, 1.0, "plan", True, assist=True),
    "active": ModeSettings(0.0, 0.1, "none", False, guard=True),
    "resistive": ModeSettings(2.0, 1.0, "start", False, guard=True),
}
ILIC_LAWS = ("link", "actuator", "both")
#: Learning gains of the executor's ILIC (the one default; ExecutionSettings and _ILIC use it).
#: beta = 2.0 N m s/rad per repetition on the task-space moment m of law (13): with the plan's
#: impedance on the ankle platform it lowers the tracking error from one repetition to the next
#: (tests/test_executor.py, tests/test_exercise_modes.py rely on it). The paper's beta_m = 0.2
#: (ilic.PAPER_GAINS) belongs to its 1-DOF link with K_z = 20 (0.01 of the feedback per iteration)
#: and is kept there to reproduce its Section 4; it is far too slow for a few repetitions here.
ILIC_BETA = 2.0
ILIC_LAMBDA = 5.0      # 1/s, z = dq' + Lambda dq
ILIC_BETA_N = 0.02     # s per repetition, law (18) on s = dF' + alpha dF
ILIC_ALPHA_N = 20.0    # 1/s, the actuator-side alpha_theta of (15)
#: N: the ligament-tension limit is enforced at SafetyLimits.ligament_tension_max less this margin,
#: which covers the error of the executor's estimate (robot_interface.foot_pose.LigamentTensionObserver)
#: against the simulated foot's true tensions. Measured on the coupled plant (tests/test_execute_real_plant.py,
#: `make run`'s 20/10 deg exercise, also there and back with the centre estimate): the foot-pose error
#: is <= 0.06 deg and the tension error <= 0.3 N at tensions up to ~20 N (the rotation-only steady-state
#: estimate: up to ~15 N). The error grows with the ligament's stiffness: near F_thres = 500 N a 20 mm
#: ligament with a 20 mm moment arm (stiffness B (F + A) / l0 ~ 6e5 N/m) turns 0.06 deg into ~12 N;
#: times a safety factor of 2 -> 25 N (a limit of 500 N is enforced at 475 N).
TENSION_ESTIMATE_MARGIN_N = 25.0


@dataclass(frozen=True)
class ExecutionSettings:
    controller: str = "impedance"
    mode: str = "passive"
    vertical_force: float = -150.0
    ramp_time: float = 0.5
    hold_fraction: float = 0.3
    hold_time: float = 0.3
    iterations: int = 1                       # repetitions of the exercise (ilic learns between them)
    there_and_back: bool = False              # run an open plan there and back even once
    ilic_law: str = "link"                    # the paper's (13) "link", (18) "actuator" or "both"
    ilic_beta: float = ILIC_BETA              # N m s/rad per iteration, learning law (13) on z
    ilic_lambda: float = ILIC_LAMBDA
    ilic_beta_n: float = ILIC_BETA_N
    ilic_alpha_n: float = ILIC_ALPHA_N
    adaptive_gain: float = 6.0                # Ch 10 Table 10.2 k
    adaptive_tau: float = 5.0                 # s, Table 10.2 forgetting
    adaptive_lambda: float = 5.0              # 1/s in the error signal (10.7)
    variable_eta: float = 20.0                # (9.8), Sec 9.2
    guard_margin: float = math.radians(3.0)   # rad beyond the plan's range before a wall pushes back
    guard_stiffness: float = 60.0             # N m/rad of the virtual walls
    guard_damping: float = 2.0                # N m s/rad inside a wall
    estimate_centre: bool = False             # online centre of rotation (8.58)-(8.63)
    centre_max_offset: float = 0.02           # m, trust region of the estimate about the nominal centre
    centre_rate: float = 0.01                 # m/s, how fast the controller's centre may move
    centre_min_samples: int = 12              # inclinometer samples before the estimate is used
    strap_stiffness: float | None = None      # N m/rad, the foot plate's strap twist (None: rigid)
    strap_translational_stiffness: float | None = None   # N/m, the strap's translation (None: rigid)
    tension_margin: float = TENSION_ESTIMATE_MARGIN_N    # N below the ligament limit it is enforced at
    compiled: bool = False

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise AnkleRehabError(f"controller = {self.controller!r}: allowed {CONTROLLERS}")
        if self.mode not in MODES:
            raise AnkleRehabError(f"mode = {self.mode!r}: allowed {MODES}")
        if self.ilic_law not in ILIC_LAWS:
            raise AnkleRehabError(f"ilic_law = {self.ilic_law!r}: allowed {ILIC_LAWS}")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 50):
            raise AnkleRehabError(f"iterations = {self.iterations!r}: allowed 1..50")
        if not -1000.0 <= self.vertical_force <= 0.0:
            raise AnkleRehabError(f"vertical_force = {self.vertical_force:g} N: allowed [-1000, 0] N (compression)")
        for name in ("strap_stiffness", "strap_translational_stiffness"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0.0):
                raise AnkleRehabError(f"{name} = {v!r}: allowed > 0 (None: rigid strap)")
        for name, hi in (("guard_margin", 0.5), ("guard_stiffness", 500.0), ("guard_damping", 50.0),
                         ("centre_max_offset", 0.05), ("centre_rate", 0.1), ("ilic_beta_n", 1.0),
                         ("ilic_alpha_n", 1000.0), ("tension_margin", 400.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v <= hi):
                raise AnkleRehabError(f"{name} = {v!r}: allowed [0, {hi:g}]")


@dataclass
class PlanData:
    """The arrays of a plan the executor needs (SI)."""

    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    q: np.ndarray
    lengths: np.ndarray
    length_rates: np.ndarray
    K: np.ndarray      # (n, 3, 3)
    B: np.ndarray
    period: float
    qdot: np.ndarray | None = None

    @classmethod
    def from_plan(cls, plan: dict) -> "PlanData":
        tr = plan["trajectory"]
        t = np.asarray(tr["time_s"], float)
        K = np.empty((t.size, 3, 3)); B = np.empty((t.size, 3, 3))
        K[:] = np.nan
        period = float(plan["control_period_s"])
        problem = timing_problem(t, period)
        if problem is not None:
            raise PlanOutsideEnvelope(f"{_REFUSED}: field {problem}")
        last = len(plan["impedance_schedule"]) - 1
        for j, seg in enumerate(plan["impedance_schedule"]):
            # the last segment holds to the end: a plan's duration is rounded up to whole periods
            end = float(seg["t_end_s"]) + (period if j == last else 0.0)
            sel = (t >= seg["t_start_s"] - 1e-12) & (t <= end + 1e-12)
            K[sel] = np.asarray(seg["stiffness_Nm_per_rad"], float)
            B[sel] = np.asarray(seg["damping_Nms_per_rad"], float)
        if np.isnan(K).any():
            k = int(np.argmax(np.isnan(K).any(axis=(1, 2))))
            raise AnkleRehabError(f"plan: field 'impedance_schedule' does not cover t = {t[k]:g} s")
        return cls(t, np.asarray(tr["platform_euler_xyz_rad"], float), np.asarray(tr["foot_euler_xyz_rate_rad_s"], float),
                   np.asarray(tr["q_rad"], float), np.asarray(tr["actuator_lengths_m"], float),
                   np.asarray(tr["actuator_velocities_m_s"], float), K, B, period,
                   np.asarray(tr["qdot_rad_s"], float) if "qdot_rad_s" in tr else None)

    @property
    def closed(self) -> bool:
        """The plan ends where it starts (within 0.5 deg), so it can be repeated as it is."""
        return bool(np.max(np.abs(self.theta[-1] - self.theta[0])) < math.radians(0.5)
                    and np.max(np.abs(self.q[-1] - self.q[0])) < math.radians(0.5))

    def there_and_back(self) -> "PlanData":
        """The plan followed by the plan reversed in time (rates negated): a repeatable cycle. The
        reversed half visits the same poses at the same speeds, so it lies in the same envelope."""
        dt = np.diff(self.t)[::-1]
        t = np.concatenate([self.t, self.t[-1] + np.cumsum(dt)])
        back = slice(-2, None, -1)
        cat = lambda a, sign=1.0: np.concatenate([a, sign * a[back]])   # noqa: E731
        return PlanData(t, cat(self.theta), cat(self.theta_dot, -1.0), cat(self.q), cat(self.lengths),
                        cat(self.length_rates, -1.0), cat(self.K), cat(self.B), self.period,
                        None if self.qdot is None else cat(self.qdot, -1.0))

    def repeated(self, iterations: int, there_and_back: bool = False) -> "PlanData":
        """What one repetition is for ``iterations`` repetitions: the plan itself when it is closed
        or run once (unless ``there_and_back``), else there and back."""
        return self if self.closed or (iterations <= 1 and not there_and_back) else self.there_and_back()


def _fail(what: str, k: int, t: float, detail: str):
    raise PlanOutsideEnvelope(f"plan outside the robot's envelope, refused before any motion: {what} at sample {k} "
                              f"(t = {t:.3f} s): {detail}")


_REFUSED = "plan outside the robot's envelope, refused before any motion"


def check_plan_limits(plan: dict, limits: SafetyLimits, model=None) -> None:
    """Raise PlanOutsideEnvelope when the limits a plan was made under (its ``limits``) are wider
    than the platform's (actuator stroke, top speed, force: ``limits``) or the model's (joint
    range), or its joint trajectory leaves the model's range: the plan was then made for another
    robot or foot, and its own checks do not hold here."""
    lim = plan.get("limits") or {}

    def wider(field: str, value, allowed: str):
        raise PlanOutsideEnvelope(f"{_REFUSED}: field 'limits/{field}' = {value} is wider than {allowed}")

    stroke = (float(np.max(limits.length_min)), float(np.min(limits.length_max)))
    rng = lim.get("actuator_length_range_m")
    if rng is not None:
        lo, hi = (float(v) for v in rng)
        if lo < stroke[0] - 1e-9 or hi > stroke[1] + 1e-9:
            wider("actuator_length_range_m", f"[{lo:.5f}, {hi:.5f}] m", f"the platform's stroke [{stroke[0]:.5f}, "
                  f"{stroke[1]:.5f}] m")
    for field, robot, unit in (("actuator_speed_max_m_s", limits.speed_max, "m/s"),
                               ("actuator_force_max_N", limits.force_max, "N")):
        v = lim.get(field)
        if v is not None and float(v) > robot * (1 + 1e-9):
            wider(field, f"{float(v):g} {unit}", f"the platform's {robot:g} {unit}")
    if model is None:
        return
    m_lo, m_hi = np.asarray(model.q_lower, float), np.asarray(model.q_upper, float)
    names = plan.get("joint_names", ["theta_a", "theta_s"])
    for field, v, bad in (("q_lower_rad", lim.get("q_lower_rad"), lambda a: a < m_lo - 1e-9),
                          ("q_upper_rad", lim.get("q_upper_rad"), lambda a: a > m_hi + 1e-9)):
        if v is not None and np.any(bad(np.asarray(v, float))):
            wider(field, f"{np.degrees(np.asarray(v, float)).round(2).tolist()} deg",
                  f"the model's range [{np.degrees(m_lo).round(2).tolist()}, {np.degrees(m_hi).round(2).tolist()}] deg")
    q = np.asarray(plan["trajectory"]["q_rad"], float)
    t = np.asarray(plan["trajectory"]["time_s"], float)
    out = np.argwhere((q < m_lo - 1e-9) | (q > m_hi + 1e-9))
    if out.size:
        k, i = (int(v) for v in out[0])
        _fail("model range", k, t[k], f"joint {names[i]} = {math.degrees(q[k, i]):.2f} deg, allowed "
                                      f"[{math.degrees(m_lo[i]):.2f}, {math.degrees(m_hi[i]):.2f}] deg (the model's)")


def check_envelope(plan: PlanData, platform: Platform, dynamics: PlatformDynamics | None, limits: SafetyLimits,
                   settings: ExecutionSettings = ExecutionSettings()) -> dict:
    """Raise PlanOutsideEnvelope unless every sample is executable; return the margins (plain data)."""
    g = platform.geometry
    n = plan.t.size
    idx = np.arange(n)
    deg = math.degrees
    m = MODE_SETTINGS[settings.mode]
    # timing first: every later check and the controller's periods rest on it (there and back: twice)
    problem = timing_problem(plan.t, plan.period, duration_max=2 * PLAN_DURATION_MAX_S)
    if problem is not None:
        raise PlanOutsideEnvelope(f"{_REFUSED}: field {problem}")
    # the impedance of every segment (each distinct K, B once): sign, symmetry, bounds; abs(K) in
    # the moment bound below is an upper bound of |K e| only for an admissible K
    KB = np.concatenate([plan.K.reshape(n, 9), plan.B.reshape(n, 9)], axis=1)
    for k in np.sort(np.unique(KB, axis=0, return_index=True)[1]):
        k = int(k)
        problem = impedance_problem(plan.K[k], plan.B[k])
        if problem is not None:
            _fail("impedance", k, plan.t[k], f"field 'impedance_schedule' {problem}")
        peak = m.stiffness_scale * float(np.linalg.eigvalsh(0.5 * (plan.K[k] + plan.K[k].T))[-1])
        if peak > STIFFNESS_MAX_NM_PER_RAD:
            _fail("impedance", k, plan.t[k], f"mode {settings.mode} scales the plan's stiffness by "
                                             f"{m.stiffness_scale:g} to eigenvalue {peak:g} N m/rad, allowed (0, "
                                             f"{STIFFNESS_MAX_NM_PER_RAD:g}] N m/rad")
    for i in range(3):
        lo, hi = limits.theta_min[i], limits.theta_max[i]
        bad = np.flatnonzero((plan.theta[:, i] < lo) | (plan.theta[:, i] > hi))
        if bad.size:
            k = int(bad[0])
            _fail("range", k, plan.t[k], f"orientation {'xyz'[i]} = {deg(plan.theta[k, i]):.2f} deg, allowed "
                                         f"[{deg(lo):.1f}, {deg(hi):.1f}] deg")
    lo, hi = limits.length_min + limits.stroke_margin, limits.length_max - limits.stroke_margin
    ev = platform.evaluate_batch(plan.theta)
    L = ev["l"]
    bad = np.argwhere((L < lo) | (L > hi))
    if bad.size:
        k, i = (int(v) for v in bad[0])
        _fail("actuator stroke", k, plan.t[k], f"actuator {i + 1} length {L[k, i]:.4f} m, allowed [{lo[i]:.4f}, {hi[i]:.4f}] m")
    J = ev["J"]
    s = np.linalg.svd(J, compute_uv=False)
    cond = s[:, 0] / np.maximum(s[:, -1], 1e-300)
    if np.any(cond > g.condition_max):
        k = int(np.argmax(cond))
        _fail("singularity", k, plan.t[k], f"condition number of J = {cond[k]:.1f}, allowed <= {g.condition_max:g}")
    w = np.abs(plan.theta_dot)
    if np.max(w) > limits.omega_max:
        k, i = np.unravel_index(int(np.argmax(w)), w.shape)
        _fail("velocity", int(k), plan.t[k], f"orientation rate {'xyz'[i]} = {plan.theta_dot[k, i]:+.3f} rad/s, allowed "
                                            f"|rate| <= {limits.omega_max:g} rad/s")
    ldot = np.einsum("nij,nj->ni", J, plan.theta_dot)
    if np.max(np.abs(ldot)) > limits.speed_max:
        k, i = np.unravel_index(int(np.argmax(np.abs(ldot))), ldot.shape)
        _fail("actuator velocity", int(k), plan.t[k], f"actuator {i + 1} speed {ldot[k, i]:+.4f} m/s, allowed "
                                                     f"|speed| <= {limits.speed_max:g} m/s")
    # forces and moments the controller may need: gravity, the impedance at the largest allowed
    # tracking error and the planned rates, and the vertical force through the null space
    sub = idx[:: max(1, n // 400)]
    peak_F, min_margin = 0.0, math.inf
    for k in sub:
        th = plan.theta[k]
        Jk = J[k]
        G = dynamics.gravity(th) if dynamics is not None else np.zeros(3)
        Kk, Bk = m.stiffness_scale * plan.K[k], m.damping_scale * plan.B[k]
        e = limits.tracking_error_max
        tau = np.abs(G) + np.abs(Kk) @ np.full(3, e) + np.abs(Bk) @ (np.abs(plan.theta_dot[k]) + 0.5)
        cap = moment_capacity_at(Jk, limits.force_max)[0]
        need = tau
        margin = np.min(cap - need)
        min_margin = min(min_margin, float(margin))
        if margin < 0:
            i = int(np.argmin(cap - need))
            _fail("moment capacity", int(k), plan.t[k], f"moment {'xyz'[i]} up to {need[i]:.1f} N m needed, capacity "
                                                        f"{cap[i]:.1f} N m with {limits.force_max:g} N actuators")
        Jp = pinv_left(Jk)
        v0 = null_vector(Jk)
        vz = ev.get("vz")
        Lhat_z = platform.pose(th).unit_vectors[:, 2] if vz is None else vz[k]
        F_tau = np.abs(Jp.T) @ tau
        lam = abs(settings.vertical_force) / max(abs(Lhat_z @ v0), 1e-6) + (np.abs(Lhat_z) @ F_tau) / max(abs(Lhat_z @ v0), 1e-6)
        F = F_tau + lam * np.abs(v0)
        peak_F = max(peak_F, float(np.max(F)))
        if np.max(F) > limits.force_max:
            i = int(np.argmax(F))
            _fail("actuator force", int(k), plan.t[k], f"actuator {i + 1} may need {F[i]:.0f} N, allowed "
                                                        f"{limits.force_max:g} N")
    return {"samples": int(n), "max_condition": float(np.max(cond)), "peak_force_bound_N": peak_F,
            "min_moment_margin_Nm": min_margin, "max_actuator_speed_m_s": float(np.max(np.abs(ldot)))}


# ================================================================================================
# Controllers on top of the impedance law
# ================================================================================================

class _Feedforward:
    """Adds gains and a feed-forward moment to the impedance law; subclasses adapt them."""

    def gains(self, k: int, K, B, theta, theta_dot, theta_dot_d=None):
        return K, B

    def moment(self, k: int, t: float, theta, theta_dot, theta_d, theta_dot_d) -> np.ndarray:
        return np.zeros(3)

    def actuator_force(self, k: int, F_meas, F_law_prev) -> np.ndarray | None:
        """A feed-forward on the actuator force commands (N), or None."""
        return None

    def end_iteration(self) -> None:
        pass


class _Chain(_Feedforward):
    """Several components in turn: gains passed through each, moments and forces summed."""

    def __init__(self, parts):
        self.parts = list(parts)

    def gains(self, k, K, B, theta, theta_dot, theta_dot_d=None):
        for p in self.parts:
            K, B = p.gains(k, K, B, theta, theta_dot, theta_dot_d)
        return K, B

    def moment(self, k, t, theta, theta_dot, theta_d, theta_dot_d):
        return sum((p.moment(k, t, theta, theta_dot, theta_d, theta_dot_d) for p in self.parts), np.zeros(3))

    def actuator_force(self, k, F_meas, F_law_prev):
        out = [f for f in (p.actuator_force(k, F_meas, F_law_prev) for p in self.parts) if f is not None]
        return sum(out[1:], out[0]) if out else None

    def end_iteration(self):
        for p in self.parts:
            p.end_iteration()

    def find(self, cls):
        return next((p for p in self.parts if isinstance(p, cls)), None)


class _LimitGuard(_Feedforward):
    """Active and resistive modes: virtual walls (spring ``k`` and damper ``b`` acting only beyond
    [lo, hi], the plan's range widened by the margin) keep the patient-driven motion inside the
    range the plan was made safe for."""

    def __init__(self, lo, hi, k: float, b: float):
        self.lo, self.hi, self.k, self.b = np.asarray(lo, float), np.asarray(hi, float), float(k), float(b)

    def moment(self, k, t, theta, theta_dot, theta_d, theta_dot_d):
        th = np.asarray(theta, float)
        over = np.maximum(th - self.hi, 0.0)
        under = np.maximum(self.lo - th, 0.0)
        inside_wall = (over > 0) | (under > 0)
        return -self.k * over + self.k * under - self.b * np.where(inside_wall, theta_dot, 0.0)


class _VariableImpedance(_Feedforward):
    """Ch 9: K from the real model's ankle stiffness table (robot_interface.ankle_environment,
    ``AnkleEnvironment.from_model`` over the plan's joint range), the schedule (9.8) at the joint
    angles the robot ESTIMATES from its measured orientation (thesis 9.1.4: theta_a, theta_s cannot
    be measured and come from the ankle-kinematics model: Gauss-Newton of the model's foot rotation
    to the measured Euler angles, warm-started from the last estimate), capped at ``CAP`` x the
    plan's stiffness."""

    STIFFNESS_FLOOR = 2.0    # N m/rad: slack ligaments near neutral give a singular K_as; the floor
                             # (joint capsule, skin) keeps the compliance (9.7) finite
    CAP = 3.0

    def __init__(self, model, plan: PlanData, eta: float):
        from biomech.kinematics import FootKinematics
        from robot_interface.ankle_environment import AnkleEnvironment

        if model is None or getattr(model, "f_stiffness", None) is None or getattr(model, "axes", None) is None:
            raise AnkleRehabError("controller 'variable' needs the ankle model (f_stiffness and axes) for its stiffness table")
        lo = np.maximum(plan.q.min(axis=0) - 0.05, model.q_lower)
        hi = np.minimum(plan.q.max(axis=0) + 0.05, model.q_upper)
        self.env = AnkleEnvironment.from_model(model, theta_a=np.linspace(lo[0], hi[0], 9),
                                               theta_s=np.linspace(lo[1], hi[1], 7), k_floor=self.STIFFNESS_FLOOR)
        if self.env.table.min_det() <= 0:
            raise AnkleRehabError("controller 'variable': the model's ankle stiffness is not positive definite over its range")
        self.sched = self.env.scheduler(eta=eta)
        self.q = plan.q
        self._fk = FootKinematics.from_model(model).f
        self._q_lo, self._q_hi = np.asarray(model.q_lower, float), np.asarray(model.q_upper, float)
        self.q_est = None

    def estimate_q(self, theta, q_guess) -> np.ndarray:
        """Joint angles whose foot orientation is closest to ``theta`` (least squares, 3 GN steps)."""
        q = np.asarray(q_guess, float).copy()
        th = np.asarray(theta, float)
        for _ in range(3):
            e, J = self._fk(q)
            e, J = np.asarray(e).ravel(), np.asarray(J)
            q = q + np.linalg.solve(J.T @ J + 1e-9 * np.eye(2), J.T @ (th - e))
        return np.clip(q, self._q_lo, self._q_hi)

    def gains(self, k, K, B, theta, theta_dot, theta_dot_d=None):
        guess = self.q[min(k, len(self.q) - 1)] if self.q_est is None else self.q_est
        self.q_est = self.estimate_q(theta, guess)
        Kv = self.sched.stiffness(theta, *self.q_est)
        Kv = 0.5 * (Kv + Kv.T)
        w, V = np.linalg.eigh(Kv)
        cap = self.CAP * float(np.max(np.linalg.eigvalsh(np.asarray(K))))
        Kv = (V * np.clip(w, 0.0, cap)) @ V.T
        # (9.8) is rank 2 (the rigid direction): keep a fifth of the plan's stiffness there
        return Kv + 0.2 * np.asarray(K), B


class _AdaptiveFeedforward(_Feedforward):
    """Ch 10 assistance adaptation: adaptive feed-forward moments F_ff = A y(theta) (10.3) on a
    normalised RBF grid with the linear error dependency (10.4), and the work-based stiffness
    adaptation (10.8)-(10.10): K' = (I - gamma v_d v_d^T) K, gamma rising while the robot's moment
    does negative work (the patient leads along the desired direction v_d), decaying otherwise."""

    def __init__(self, period: float, k_gain: float, tau: float, lam: float, work=None):
        from robot_interface.adaptation import EDF, FeedForwardParams, NormalisedRBF, WorkStiffnessParams

        self.rbf = NormalisedRBF.grid([-0.8, -0.6, -0.8], [0.8, 0.6, 0.8], 0.2)
        self.A = np.zeros((3, self.rbf.n_basis))
        self.p = FeedForwardParams(tau=tau, k=k_gain)
        self.work = work or WorkStiffnessParams()
        self.lam, self.dt, self.edf = lam, period, EDF.LINEAR
        self.gamma = 0.0
        self.v_d = np.array([1.0, 0.0, 0.0])
        self._tau_prev = np.zeros(3)      # robot moment on the patient over the last period (N m)
        self._theta_prev = None
        self._K = None

    def gains(self, k, K, B, theta, theta_dot, theta_dot_d=None):
        from robot_interface.adaptation import gamma_rate, modified_stiffness

        theta = np.asarray(theta, float)
        if self._theta_prev is not None:
            w = float(self._tau_prev @ (theta - self._theta_prev))      # J, incremental work of (10.10) (assumed: per control period)
            self.gamma = float(np.clip(self.gamma + self.dt * gamma_rate(self.gamma, w, self.work), 0.0,
                                       self.work.gamma_max))
        self._theta_prev = theta.copy()
        if theta_dot_d is not None and np.linalg.norm(theta_dot_d) > 1e-6:
            self.v_d = np.asarray(theta_dot_d, float) / np.linalg.norm(theta_dot_d)   # held when the plan stops
        Kp = modified_stiffness(np.asarray(K, float), self.gamma, self.v_d)
        self._K, self._B = 0.5 * (Kp + Kp.T), np.asarray(B, float)    # symmetric part: the law needs K >= 0
        return self._K, B

    def moment(self, k, t, theta, theta_dot, theta_d, theta_dot_d):
        from robot_interface.adaptation import direction_of_motion, error_signal, feedforward_rate

        y = self.rbf.y(theta)
        x_e, xd_e = theta_d - theta, theta_dot_d - theta_dot
        v = direction_of_motion(theta_dot, theta_dot_d)
        eps = error_signal(self.edf, x_e, xd_e, v, self.lam, 0.05)
        self.A = self.A + self.dt * feedforward_rate(self.A, y, eps, self.p)
        ff = self.A @ y
        if self._K is not None:
            self._tau_prev = ff + self._K @ x_e + self._B @ xd_e
        return ff


class _ILIC(_Feedforward):
    """Iterative learning over repetitions of the exercise (the ILIC paper, Li, Liu & Yu 2018), both
    learning laws, written once in :mod:`robot_interface.ilic` (gains: :data:`ILIC_BETA` ...):

    * link side (13): a feed-forward moment m_k(t) (N m, the paper's m in (12)),
      m_{k+1} = m_k - beta z_k, z = dq' + Lambda dq, dq = theta - theta_d (position-tracking case,
      tau_l = 0 in (10));
    * actuator side (18): a feed-forward n_k(t) on the four actuator force commands (N; the paper's
      n in the motor torque (17)), n_{k+1} = n_k - beta_n s_k with the sliding vector (15) of the
      actuator-side error: dtheta = theta - theta_d is the load-cell force error over the spring,
      so s = dF' + alpha dF (N/s), dF = F_measured - F_law (the impedance law's force one period
      earlier). It learns what the inner force loop repeatedly fails to deliver (rod friction,
      reflected actuator mass), the repetitive d_a of (2).

    [ASSUMPTION] The load-cell noise enters dF' directly, so the update of n is smoothed over 11
    samples (33 ms; a "Q-filter", not in the paper) before it is applied. The first repetition
    starts from the unloaded robot (the vertical force and gravity compensation build up): it does
    not share the initial condition the paper's proof needs (the reset of every iteration), so (18)
    learns from the second repetition on (learning its start-up transient made the next repetition
    diverge)."""

    SMOOTH = 11
    LEAD = 1       # samples from a command to the load-cell sample that shows its error

    def __init__(self, n: int, beta: float = ILIC_BETA, lam: float = ILIC_LAMBDA, law: str = "link",
                 beta_n: float = ILIC_BETA_N, alpha_n: float = ILIC_ALPHA_N, period: float = 0.003):
        self.period = float(period)
        self.m = np.zeros((n, 3))
        self.z = np.zeros((n, 3))
        self.nf = np.zeros((n, 4))
        self.s = np.zeros((n, 4))
        self.beta, self.lam, self.law, self.beta_n, self.alpha_n = beta, lam, law, beta_n, alpha_n
        self._dF_prev = None
        self.iteration = 0

    def moment(self, k, t, theta, theta_dot, theta_d, theta_dot_d):
        k = min(k, self.m.shape[0] - 1)
        self.z[k] = impedance_error(theta - theta_d, theta_dot - theta_dot_d, self.lam)
        return self.m[k] if self.law in ("link", "both") else np.zeros(3)

    def actuator_force(self, k, F_meas, F_law_prev):
        if self.law == "link":
            return None
        k = min(k, self.nf.shape[0] - 1)
        if F_law_prev is not None and k > 0 and np.all(np.isfinite(F_meas)):
            dF = np.asarray(F_meas, float) - np.asarray(F_law_prev, float)
            dF_rate = np.zeros(4) if self._dF_prev is None else (dF - self._dF_prev) / self.period
            self._dF_prev = dF
            j = k - self.LEAD
            if j >= 0:
                self.s[j] = sliding_error(dF, dF_rate, self.alpha_n)   # the error of the command sent LEAD periods ago
        return self.nf[k]

    def end_iteration(self):
        self.m = learning_update(self.m, self.z, self.beta)
        self.z[:] = 0.0
        if self.law != "link" and self.iteration >= 1:
            w = np.ones(self.SMOOTH) / self.SMOOTH
            upd = np.column_stack([np.convolve(self.s[:, i], w, mode="same") for i in range(4)])
            self.nf = learning_update(self.nf, upd, self.beta_n)
        self.s[:] = 0.0
        self._dF_prev = None
        self.iteration += 1


# ================================================================================================
# Execution
# ================================================================================================

@dataclass
class ExecutionResult:
    """Everything logged (SI, one row per control period) and the events; plain data."""

    log: dict
    safety_events: list
    stopped: bool
    completed: bool
    envelope: dict
    settings: dict

    def summary(self) -> dict:
        L = self.log
        err = L["theta_d"] - L["theta"]
        run = ~L["stopping"].astype(bool)
        e = err[run] if run.any() else err
        rms = np.degrees(np.sqrt(np.mean(e ** 2, axis=0))) if e.size else np.zeros(3)
        lig = L.get("ligament_tension")
        extra = {}
        if "theta_true" in L:    # simulation: tracking of the TRUE platform orientation too
            et = (L["theta_d"] - L["theta_true"])[run] if run.any() else L["theta_d"] - L["theta_true"]
            r = np.degrees(np.sqrt(np.mean(et ** 2, axis=0)))
            extra["rms_error_true_deg"] = {"x": float(r[0]), "y": float(r[1]), "z": float(r[2])}
            est = np.degrees(np.max(np.abs(L["theta_true"] - L["theta"]), axis=0))
            extra["max_estimation_error_deg"] = {"x": float(est[0]), "y": float(est[1]), "z": float(est[2])}
        it = L.get("iteration")
        if it is not None and it.size and int(np.max(it)) > 0:
            # a learning controller is judged by the error of each repetition
            def by_repetition(errors):
                out = []
                for i in range(int(np.max(it)) + 1):
                    sel = (it == i) & run
                    r_i = np.degrees(np.sqrt(np.mean(errors[sel] ** 2, axis=0))) if sel.any() else np.full(3, np.nan)
                    out.append({"x": float(r_i[0]), "y": float(r_i[1]), "z": float(r_i[2])})
                return out

            extra["rms_error_by_repetition_deg"] = by_repetition(err)
            if "theta_true" in L:
                extra["rms_error_true_by_repetition_deg"] = by_repetition(L["theta_d"] - L["theta_true"])
        dt = float(self.settings.get("control_period_s", 0.003))
        # work on the foot (J): net, and its positive (energy put in) and negative (energy taken out)
        # parts; the robot's own estimate from the load cells (tau_int . theta_dot: its moment about
        # its centre, no null-space force) and, in simulation, the true strap and voluntary joint
        # moments times the true joint rates ("robot_true" also holds the work of the -150 N
        # compression: the foot's point at the robot's centre moves a few mm with the biaxial ankle)
        def parts(power):
            power = np.nan_to_num(np.asarray(power, float))
            return {"net": float(np.sum(power) * dt), "positive": float(np.sum(np.maximum(power, 0.0)) * dt),
                    "negative": float(np.sum(np.minimum(power, 0.0)) * dt)}

        work = {"robot_estimate": parts(np.einsum("ij,ij->i", L["tau_int"], L["theta_dot"]))}
        if "foot_qdot_true" in L:
            qd = L["foot_qdot_true"]
            if "strap_joint_moment_true" in L:
                work["robot_true"] = parts(np.einsum("ij,ij->i", L["strap_joint_moment_true"], qd))
            if "patient_moment_true" in L:
                work["patient_true"] = parts(np.einsum("ij,ij->i", L["patient_moment_true"], qd))
        extra["work_J"] = work
        if "tau_ff" in L and np.isfinite(L["tau_ff"]).any():
            extra["rms_feedforward_Nm"] = float(np.sqrt(np.nanmean(np.sum(L["tau_ff"] ** 2, axis=1))))
        if "ligament_tension_true" in L and np.isfinite(L["ligament_tension_true"]).any():
            extra["peak_ligament_tension_true_N"] = float(np.nanmax(L["ligament_tension_true"]))
        extra.update(self._estimate_errors())
        return {
            "rms_error_deg": {"x": float(rms[0]), "y": float(rms[1]), "z": float(rms[2])},
            "peak_actuator_force_N": float(np.max(np.abs(L["F_meas"]))) if L["F_meas"].size else 0.0,
            "peak_command_force_N": float(np.max(np.abs(L["F_cmd"]))) if L["F_cmd"].size else 0.0,
            "peak_ligament_tension_N": float(np.nanmax(lig)) if lig is not None and np.size(lig) and np.isfinite(lig).any() else None,
            "vertical_force_N": {"mean": float(np.nanmean(L["f_vert"])) if L["f_vert"].size else None},
            "safety_events": [ev.as_dict() for ev in self.safety_events],
            "stopped": self.stopped, "completed": self.completed,
            "samples": int(L["t"].size), "envelope": self.envelope, "settings": self.settings,
            **extra,
        }


    def _estimate_errors(self) -> dict:
        """The ligament-tension estimate against the simulated truth (when there is one): its error
        per ligament and overall (max, rms), the pose estimate's (deg), and the enforced limit."""
        L, out = self.log, {}
        lim = self.settings.get("ligament_tension_limit")
        if lim is not None:
            out["ligament_tension_limit"] = {k: v for k, v in lim.items() if k != "ligament_names"}
        if "foot_q_est" in L and "foot_q_true" in L and L["foot_q_true"].shape == L["foot_q_est"].shape:
            e = np.degrees(L["foot_q_est"] - L["foot_q_true"])
            ok = np.all(np.isfinite(e), axis=1)
            if ok.any():
                out["pose_estimate_error_deg"] = {
                    j: {"max": float(np.max(np.abs(e[ok, i]))), "rms": float(np.sqrt(np.mean(e[ok, i] ** 2)))}
                    for i, j in enumerate(("theta_a", "theta_s"))}
        est, true = L.get("ligament_tension"), L.get("ligament_tension_true")
        if lim is None or est is None or true is None or est.shape != true.shape:
            return out
        e = est - true
        ok = np.all(np.isfinite(e), axis=1)
        if not ok.any():
            return out
        e = e[ok]
        per = {n: {"max": float(np.max(np.abs(e[:, i]))), "rms": float(np.sqrt(np.mean(e[:, i] ** 2)))}
               for i, n in enumerate(lim["ligament_names"])}
        worst = max(per, key=lambda n: per[n]["max"])
        out["tension_estimate_error_N"] = {"max": per[worst]["max"], "max_ligament": worst,
                                           "rms": float(np.sqrt(np.mean(e ** 2))), "per_ligament": per,
                                           "covered_by_margin": bool(per[worst]["max"] <= lim["margin_N"])}
        return out


#: simulation-only signals a simulated driver may put in Measurements.extras -> log keys
_SIM_EXTRAS = {"theta_true": ("ee_euler_xyz", 3), "foot_q_true": ("foot_q", 2),
               "ligament_tension_true": ("ligament_tension_true", None),
               "interaction_wrench_true": ("interaction_wrench", 6),
               "patient_moment_true": ("voluntary_moment", 2), "strap_joint_moment_true": ("strap_joint_moment", 2),
               "foot_qdot_true": ("foot_qdot", 2)}

_LOG_KEYS = ("t", "t_meas", "theta_d", "theta_ref", "theta", "theta_dot", "lengths", "F_meas", "F_cmd", "F_law",
             "tau_cmd", "tau_ff", "tau_int", "f_vert", "K_diag", "centre", "stopping", "iteration")


def _controller_parts(settings: ExecutionSettings, mode: ModeSettings, pd: PlanData, model, limits: SafetyLimits):
    n = pd.t.size
    parts = []
    if settings.controller == "variable":
        parts.append(_VariableImpedance(model, pd, settings.variable_eta))
    elif settings.controller == "ilic":
        parts.append(_ILIC(n, settings.ilic_beta, settings.ilic_lambda, settings.ilic_law, settings.ilic_beta_n,
                           settings.ilic_alpha_n, pd.period))
    if settings.controller == "adaptive" or mode.assist:
        parts.append(_AdaptiveFeedforward(pd.period, settings.adaptive_gain, settings.adaptive_tau,
                                          settings.adaptive_lambda))
    if mode.guard:
        lo = np.maximum(pd.theta.min(axis=0) - settings.guard_margin, limits.theta_min)
        hi = np.minimum(pd.theta.max(axis=0) + settings.guard_margin, limits.theta_max)
        parts.append(_LimitGuard(lo, hi, settings.guard_stiffness, settings.guard_damping))
    return _Chain(parts)


class _CentreEstimator:
    """Thesis 8.4.2 online: pivot and yaw from lengths + inclinometer (8.58)-(8.59), RLS of the
    fixed centre (8.60); :meth:`centre` moves the controller's centre toward the estimate at a
    limited rate once enough samples are in, inside a trust region about the nominal centre."""

    def __init__(self, platform: Platform, settings: ExecutionSettings, period: float):
        from robot_interface.impedance import CentreOfRotationRLS

        self.platform = platform
        self.nominal = np.asarray(platform.geometry.centre, float).copy()
        self.rls = CentreOfRotationRLS(self.nominal)
        self.s, self.period = settings, period
        self.current = self.nominal.copy()
        self._rho = None
        self.samples = 0
        self.failures = 0

    def update(self, m) -> None:
        from biomech.kinematics import rotation_zxy
        from robot_interface.impedance import pivot_yaw_estimate

        if m.inclinometer is None or not np.all(np.isfinite(m.inclinometer)):
            return
        phi_x, phi_y = (float(v) for v in m.inclinometer)
        try:
            yaw, t0 = pivot_yaw_estimate(self.platform, m.lengths, phi_x, phi_y, rho0=self._rho)
        except SolverError:
            self.failures += 1
            return
        self._rho = np.r_[yaw, t0]
        self.rls.update(rotation_zxy([phi_x, phi_y, yaw]), t0)
        self.samples += 1

    def centre(self) -> np.ndarray:
        if self.samples >= self.s.centre_min_samples:
            est = self.rls.centre
            d = est - self.nominal
            r = float(np.linalg.norm(d))
            if r > self.s.centre_max_offset:
                est = self.nominal + d * (self.s.centre_max_offset / r)
            step = est - self.current
            n = float(np.linalg.norm(step))
            lim = self.s.centre_rate * self.period
            self.current = self.current + (step if n <= lim else step * (lim / n))
        return self.current


def execute(plan: dict, driver: Driver, platform: Platform, dynamics: PlatformDynamics,
            settings: ExecutionSettings = ExecutionSettings(), limits: SafetyLimits | None = None,
            model=None, monitor=None, recorder=None) -> ExecutionResult:
    """Check the plan against the envelope (raises PlanOutsideEnvelope before any motion), then run it.

    ``monitor(k, t, theta, tau_int, measurements)``, called every period (theta, tau_int None when the
    controller gave none): a returned plan sample index is where the reference continues from (the
    assessment's turn back at a measured limit, robot_interface.assessment); not a safety stop.
    ``recorder(row)``, called every period after the command went out: that period's log row (a dict
    of the log keys), e.g. robot_interface.live_log.LiveLog, which writes it to disk as the run goes."""
    limits = limits or SafetyLimits.from_platform(platform.geometry)
    check_plan_limits(plan, limits, model)
    pd = PlanData.from_plan(plan).repeated(settings.iterations, settings.there_and_back)
    envelope = check_envelope(pd, platform, dynamics, limits, settings)
    mode = MODE_SETTINGS[settings.mode]
    ctrl = ImpedanceController(platform, dynamics, ImpedanceParams(vertical_force=settings.vertical_force,
                                                                    outer_period=pd.period,
                                                                    inner_period=pd.period / round(pd.period / 0.00075)),
                               compiled=settings.compiled)
    hold_law = ImpedanceController(platform, dynamics, ctrl.params)
    n = pd.t.size
    ff = _controller_parts(settings, mode, pd, model, limits)
    cor = _CentreEstimator(platform, settings, pd.period) if settings.estimate_centre else None
    safety = SafetyMonitor(limits if mode.tracking_checked else _no_tracking(limits), pd.period)
    tension = _tension_estimate(model, platform, dynamics, settings, limits, pd.period)
    tension_log: list = []
    log = {k: [] for k in _LOG_KEYS}
    sim_log: dict = {}
    stop: SafeStop | None = None
    open_loop = False
    F_hold = None
    completed = False
    iterations = settings.iterations
    robot_fault_of = getattr(driver, "fault", None)     # Driver.fault; a duck-typed driver may have none
    t0 = driver.now()
    m0 = driver.read_sensors()
    theta_start = platform.forward_kinematics(m0.lengths, theta0=pd.theta[0], residual_tol=1e-3)
    ctrl.reset(theta_start)
    safety.prime(m0.forces)
    F_last = np.asarray(m0.forces, float).copy()
    F_law_prev = None
    t_meas_prev = None
    step = 0
    for it in range(iterations):
        k_run = -1
        while True:
            # past the plan's last sample only to finish a safe stop's ramp and hold
            k_run += 1
            if k_run >= n and stop is None:
                break
            k = min(k_run, n - 1)
            t = t0 + step * pd.period
            driver.wait_until(t)
            m = driver.read_sensors()
            new_sample = m.t != t_meas_prev
            t_meas_prev = m.t
            if cor is not None and new_sample and stop is None:
                cor.update(m)
                ctrl.set_centre(cor.centre())
            # the robot's reference: the plan, the start pose (resistive) or none (transparent)
            if mode.reference == "plan":
                th_d, thd_d = pd.theta[k], pd.theta_dot[k]
            elif mode.reference == "start":
                th_d, thd_d = pd.theta[0], np.zeros(3)
            else:
                th_d, thd_d = ctrl.theta.copy(), np.zeros(3)
            K = mode.stiffness_scale * pd.K[k]
            B = mode.damping_scale * pd.B[k]
            ev = safety.check_sensors(t, m, pd.length_rates[k] if (stop is None and mode.reference == "plan") else None)
            if ev is None and stop is None and robot_fault_of is not None:
                robot_fault = robot_fault_of()
                if robot_fault:
                    ev = safety._event(t, "robot", robot_fault)
            cmd = None
            F_ff = None
            if ev is None and not open_loop:
                if stop is not None:
                    th_d, thd_d = stop.theta_hold, np.zeros(3)
                    K = stop.stiffness(t)
                try:
                    K, B = ff.gains(k, K, B, ctrl.theta, ctrl.theta_dot, thd_d) if stop is None else (K, B)
                    tau_ff = ff.moment(k, t, ctrl.theta, ctrl.theta_dot, th_d if mode.reference == "plan" else pd.theta[k],
                                       thd_d if mode.reference == "plan" else pd.theta_dot[k])
                    F_ff = ff.actuator_force(k, m.forces, F_law_prev) if new_sample else None
                    if stop is not None:
                        tau_ff = tau_ff * stop.feedforward_scale(t)
                        F_ff = None if F_ff is None else F_ff * stop.feedforward_scale(t)
                    cmd = ctrl.step(m.lengths, th_d, thd_d, tau_ff, stiffness=K, damping=B)
                except SolverError as exc:
                    ev = safety._event(t, "fk", str(exc))
                except AnkleRehabError as exc:
                    ev = safety._event(t, "controller", str(exc))
            tau_int = None
            if cmd is not None:
                G = dynamics.gravity(cmd.theta)
                tau_int = cmd.J.T @ np.asarray(m.forces) - G
                if ev is None:
                    ev = safety.check_state(t, m, cmd.theta, cmd.theta_dot, th_d if stop is None else cmd.theta,
                                            cmd.J, tau_int, F_last if stop is None else None)
            q_est = t_lig = None
            if tension is not None and cmd is not None:
                q_est, t_lig = tension["observer"].update(cmd.theta, m.forces, tau_int, m.lengths, ctrl.centre, pd.q[k])
                if ev is None and stop is None and t_lig is not None:
                    ev = safety.check_ligament_tension(t, t_lig, tension["enforced_N"], model.ligament_names,
                                                       tension["max_N"], settings.tension_margin)
            if tension is not None:
                tension_log.append((np.full(2, np.nan) if q_est is None else q_est,
                                    np.full(model.n_lig, np.nan) if t_lig is None else t_lig))
            if monitor is not None:
                jump = monitor(k, t - t0, None if cmd is None else cmd.theta, tau_int, m)
                if jump is not None and ev is None and stop is None and 0 <= int(jump) < n:
                    k_run = int(jump) - 1        # the next period runs sample ``jump``
            if ev is not None and stop is None:
                theta_hold = ctrl.theta.copy()
                # a transparent mode has no stiffness of its own: hold with the plan's
                K_stop = np.asarray(K, float) if mode.stiffness_scale > 0 else np.asarray(pd.K[k], float)
                stop = SafeStop(t, theta_hold, K_stop, settings.ramp_time, settings.hold_fraction, settings.hold_time)
            if ev is not None and ev.kind in SENSOR_KINDS + ("controller", "robot"):
                if not open_loop:
                    open_loop = True
                    F_hold = _holding_force(hold_law, platform, stop.theta_hold)
                    F_open0 = F_last.copy()
            if open_loop:
                s = stop.blend(t)
                F_req = (1 - s) * F_open0 + s * F_hold
            elif cmd is not None and (ev is None or stop is not None):
                F_req = cmd.force if F_ff is None else cmd.force + F_ff
                F_law_prev = cmd.force
            else:
                F_req = F_last
            F_out = safety.limit_command(F_req)
            driver.write_actuator_forces(F_out)
            F_last = F_out
            # ---- log ----
            log["t"].append(t - t0); log["t_meas"].append(m.t - t0); log["theta_d"].append(pd.theta[k])
            log["theta_ref"].append(np.asarray(th_d, float).copy())
            log["theta"].append(cmd.theta if cmd is not None else ctrl.theta.copy())
            log["theta_dot"].append(cmd.theta_dot if cmd is not None else ctrl.theta_dot.copy())
            log["lengths"].append(np.asarray(m.lengths)); log["F_meas"].append(np.asarray(m.forces))
            log["F_cmd"].append(F_out); log["F_law"].append(F_req)
            log["tau_cmd"].append(cmd.tau if cmd is not None else np.full(3, np.nan))
            log["tau_ff"].append(np.asarray(tau_ff, float) if cmd is not None else np.full(3, np.nan))
            log["tau_int"].append(tau_int if tau_int is not None else np.full(3, np.nan))
            vz = platform.f_kinematics(log["theta"][-1], ctrl.centre)[3].full()[:, 2]
            log["f_vert"].append(float(vz @ np.asarray(m.forces)) if np.all(np.isfinite(m.forces)) else np.nan)
            log["K_diag"].append(np.diag(np.asarray(K, float)).copy())
            log["centre"].append(ctrl.centre.copy())
            log["stopping"].append(stop is not None); log["iteration"].append(it)
            if recorder is not None:
                recorder({key: log[key][-1] for key in _LOG_KEYS})
            for key, (name, size) in _SIM_EXTRAS.items():   # simulation truth, never used for control
                v = m.extras.get(name)
                sim_log.setdefault(key, []).append(np.asarray(v, float).ravel() if v is not None else None)
            step += 1
            if stop is not None and stop.done(t):
                break
        if stop is not None:
            break
        ff.end_iteration()
    else:
        completed = True
    if stop is not None:
        driver.safe_hold()
    out = {k: np.array(v, dtype=float) for k, v in log.items()}
    for key, rows in sim_log.items():
        if rows and all(r is not None and r.shape == rows[0].shape for r in rows):
            out[key] = np.array(rows, dtype=float)
    if tension is not None and tension_log:
        out["foot_q_est"] = np.array([r[0] for r in tension_log], float)
        out["ligament_tension"] = np.array([r[1] for r in tension_log], float)
    info = {"controller": settings.controller, "mode": settings.mode, "iterations": iterations,
            "repetition": "as planned" if pd.t.size == PlanData.from_plan(plan).t.size else "there and back",
            "vertical_force_N": settings.vertical_force, "control_period_s": pd.period}
    if settings.controller == "ilic":
        info["ilic_law"] = settings.ilic_law
    if tension is not None:
        info["ligament_tension_limit"] = {"limit_N": tension["max_N"], "margin_N": settings.tension_margin,
                                          "enforced_at_N": tension["enforced_N"],
                                          "estimate": "foot pose from the lengths, wrench, strap and centre; "
                                                      "the model's viscoelastic ligaments along it",
                                          "ligament_names": list(model.ligament_names)}
    if cor is not None:
        info["centre_estimate"] = {"samples": cor.samples, "failures": cor.failures,
                                   "estimate_offset_m": (cor.rls.centre - cor.nominal).tolist(),
                                   "used_offset_m": (cor.current - cor.nominal).tolist()}
    return ExecutionResult(out, list(safety.events), stop is not None, completed, envelope, info)


def _tension_estimate(model, platform, dynamics, settings: ExecutionSettings, limits: SafetyLimits, period: float):
    """The online ligament-tension estimate and the limit it is held to (None without a model)."""
    if model is None or getattr(model, "f_rhs_passive", None) is None:
        return None
    from robot_interface.foot_pose import LigamentTensionObserver

    top = limits.ligament_tension_max if limits.ligament_tension_max is not None else model.constants.force_cap_N
    enforced = float(top) - settings.tension_margin
    if enforced <= 0.0:
        raise AnkleRehabError(f"tension_margin = {settings.tension_margin:g} N: must be below the ligament "
                              f"limit {float(top):g} N")
    obs = LigamentTensionObserver(model, platform, dynamics, period, settings.strap_stiffness,
                                  settings.strap_translational_stiffness)
    return {"observer": obs, "max_N": float(top), "enforced_N": enforced}


def _no_tracking(limits: SafetyLimits) -> SafetyLimits:
    import dataclasses
    return dataclasses.replace(limits, tracking_error_max=1e3)


def _holding_force(law: ImpedanceController, platform: Platform, theta) -> np.ndarray:
    """Gravity compensation and the vertical force at the hold pose, no stiffness (open-loop hold)."""
    law.reset(theta)
    cmd = law.step(platform.lengths(theta), theta, stiffness=np.zeros((3, 3)), damping=np.zeros((3, 3)))
    return cmd.force


def ligament_tensions(model, theta, q_plan, iteration, n_plan) -> np.ndarray:
    """The rotation-only estimate (post hoc): the model's steady-state tensions (f_static) at q from
    the platform orientation alone by Gauss-Newton on the model's foot kinematics (warm start: the
    planned q), as if the foot rotated about the platform's centre with a rigid strap. The executor
    estimates online instead (robot_interface.foot_pose.LigamentTensionObserver); this one is kept
    as the reference that estimate is compared with (tests/test_execute_real_plant.py)."""
    from biomech.kinematics import FootKinematics

    fk = FootKinematics.from_model(model)
    N = theta.shape[0]
    idx = np.arange(N) % n_plan
    q = np.asarray(q_plan, float)[idx].copy()
    f = fk.f.map(N)
    ok = np.all(np.isfinite(theta), axis=1)
    th = np.where(ok[:, None], theta, 0.0)
    for _ in range(4):
        e, Jm = f(q.T)
        e = np.asarray(e).T
        J = np.asarray(Jm).reshape(3, N, 2).transpose(1, 0, 2)
        r = th - e
        JTJ = np.einsum("nki,nkj->nij", J, J) + 1e-9 * np.eye(2)
        q = q + np.linalg.solve(JTJ, np.einsum("nki,nk->ni", J, r)[..., None])[..., 0]
    q = np.clip(q, model.q_lower, model.q_upper)
    t_lig = np.asarray(model.f_static.map(N)(q.T, np.repeat(np.asarray(model.p_nominal)[:, None], N, axis=1))[0]).T
    t_lig[~ok] = np.nan
    return t_lig


def executed_joint_trajectory(plan: dict, iterations: int = 1, there_and_back: bool = False):
    """(t, q, qdot) of the joint trajectory the executor runs for ``iterations`` repetitions (each
    repetition as :meth:`PlanData.repeated`): the target a simulated patient follows."""
    pd = PlanData.from_plan(plan).repeated(iterations, there_and_back)
    qdot = pd.qdot if pd.qdot is not None else np.gradient(pd.q, pd.t, axis=0)
    n = pd.t.size
    t = np.arange(n * iterations) * pd.period
    return t, np.tile(pd.q, (iterations, 1)), np.tile(qdot, (iterations, 1))
