"""The plan executor: an exported exercise plan carried out on a robot through a :class:`Driver`.

1. :func:`check_envelope` checks the whole plan against the robot's envelope BEFORE anything moves:
   orientation range, actuator stroke, singularity, orientation rate and actuator speed, and the
   actuator forces and moments the chosen mode needs (gravity, vertical force, the impedance at the
   largest allowed tracking error) against the force limit and the moment capacity at every pose.
   A plan outside it raises :class:`PlanOutsideEnvelope` (an AnkleRehabError) naming the sample,
   the quantity, its value and the allowed range.
2. :func:`execute` runs the plan at the plan's control period: read sensors, safety checks,
   controller (``impedance`` | ``variable`` | ``adaptive`` | ``ilic``) in an exercise mode
   (``passive`` | ``assisted`` | ``active`` | ``resistive``), command limiting, write; a violation
   starts the safe stop of :mod:`robot_interface.safety`. Every signal is logged.

Exercise modes (thesis 1.1 / 3.1): passive = the robot moves the relaxed foot along the plan (plan
impedance); assisted = the patient contributes, the robot assists at reduced stiffness; active = the
robot is nearly transparent (low impedance, gravity compensated), the plan only guides; resistive =
the robot opposes motion as a spring about the starting pose (strength training).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from anklerehab.errors import AnkleRehabError, ModelRangeError, SolverError
from robot_interface.driver import Driver, Measurements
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
    """Scaling of the plan's impedance per exercise mode and whether the plan is tracked."""

    stiffness_scale: float
    damping_scale: float
    follow_plan: bool
    tracking_checked: bool


MODE_SETTINGS = {
    "passive": ModeSettings(1.0, 1.0, True, True),
    "assisted": ModeSettings(0.5, 1.0, True, True),
    "active": ModeSettings(0.05, 0.25, True, False),
    "resistive": ModeSettings(2.0, 1.0, False, False),
}


@dataclass(frozen=True)
class ExecutionSettings:
    controller: str = "impedance"
    mode: str = "passive"
    vertical_force: float = -150.0
    ramp_time: float = 0.5
    hold_fraction: float = 0.3
    hold_time: float = 0.3
    iterations: int = 1                       # ilic: repetitions of the plan with learning between them
    ilic_beta: float = 2.0                    # N m s/rad per iteration, learning law (13) on z
    ilic_lambda: float = 5.0                  # 1/s, z = dq' + Lambda dq
    adaptive_gain: float = 6.0                # Ch 10 Table 10.2 k
    adaptive_tau: float = 5.0                 # s, Table 10.2 forgetting
    adaptive_lambda: float = 5.0              # 1/s in the error signal (10.7)
    variable_eta: float = 20.0                # (9.8), Sec 9.2
    compiled: bool = False

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise AnkleRehabError(f"controller = {self.controller!r}: allowed {CONTROLLERS}")
        if self.mode not in MODES:
            raise AnkleRehabError(f"mode = {self.mode!r}: allowed {MODES}")
        if not (isinstance(self.iterations, int) and 1 <= self.iterations <= 50):
            raise AnkleRehabError(f"iterations = {self.iterations!r}: allowed 1..50")
        if not -1000.0 <= self.vertical_force <= 0.0:
            raise AnkleRehabError(f"vertical_force = {self.vertical_force:g} N: allowed [-1000, 0] N (compression)")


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

    @classmethod
    def from_plan(cls, plan: dict) -> "PlanData":
        tr = plan["trajectory"]
        t = np.asarray(tr["time_s"], float)
        K = np.empty((t.size, 3, 3)); B = np.empty((t.size, 3, 3))
        K[:] = np.nan
        for seg in plan["impedance_schedule"]:
            sel = (t >= seg["t_start_s"] - 1e-12) & (t <= seg["t_end_s"] + 1e-12)
            K[sel] = np.asarray(seg["stiffness_Nm_per_rad"], float)
            B[sel] = np.asarray(seg["damping_Nms_per_rad"], float)
        if np.isnan(K).any():
            k = int(np.argmax(np.isnan(K).any(axis=(1, 2))))
            raise AnkleRehabError(f"plan: field 'impedance_schedule' does not cover t = {t[k]:g} s")
        return cls(t, np.asarray(tr["platform_euler_xyz_rad"], float), np.asarray(tr["foot_euler_xyz_rate_rad_s"], float),
                   np.asarray(tr["q_rad"], float), np.asarray(tr["actuator_lengths_m"], float),
                   np.asarray(tr["actuator_velocities_m_s"], float), K, B, float(plan["control_period_s"]))


def _fail(what: str, k: int, t: float, detail: str):
    raise PlanOutsideEnvelope(f"plan outside the robot's envelope, refused before any motion: {what} at sample {k} "
                              f"(t = {t:.3f} s): {detail}")


def check_envelope(plan: PlanData, platform: Platform, dynamics: PlatformDynamics | None, limits: SafetyLimits,
                   settings: ExecutionSettings = ExecutionSettings()) -> dict:
    """Raise PlanOutsideEnvelope unless every sample is executable; return the margins (plain data)."""
    g = platform.geometry
    n = plan.t.size
    idx = np.arange(n)
    deg = math.degrees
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
    m = MODE_SETTINGS[settings.mode]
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

    def end_iteration(self) -> None:
        pass


class _VariableImpedance(_Feedforward):
    """Ch 9: K from the real model's ankle stiffness table (robot_interface.ankle_environment,
    ``AnkleEnvironment.from_model`` over the plan's joint range) at the planned joint angles, the
    schedule (9.8), capped at ``CAP`` x the plan's stiffness."""

    STIFFNESS_FLOOR = 2.0    # N m/rad: slack ligaments near neutral give a singular K_as; the floor
                             # (joint capsule, skin) keeps the compliance (9.7) finite
    CAP = 3.0

    def __init__(self, model, plan: PlanData, eta: float):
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

    def gains(self, k, K, B, theta, theta_dot, theta_dot_d=None):
        Kv = self.sched.stiffness(theta, *self.q[min(k, len(self.q) - 1)])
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
            w = float(self._tau_prev @ (theta - self._theta_prev))      # J, incremental work (spec 10-5)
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
    """Iterative learning (seed 001, law (13)) of a feed-forward moment m_k(t) over repetitions of
    the plan: m_{k+1} = m_k - beta z_k, z = dq' + Lambda dq, dq = theta - theta_d."""

    def __init__(self, n: int, beta: float, lam: float):
        self.m = np.zeros((n, 3))
        self.z = np.zeros((n, 3))
        self.beta, self.lam = beta, lam

    def moment(self, k, t, theta, theta_dot, theta_d, theta_dot_d):
        k = min(k, self.m.shape[0] - 1)
        self.z[k] = (theta_dot - theta_dot_d) + self.lam * (theta - theta_d)
        return self.m[k]

    def end_iteration(self):
        self.m = self.m - self.beta * self.z
        self.z[:] = 0.0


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
        if "ligament_tension_true" in L and np.isfinite(L["ligament_tension_true"]).any():
            extra["peak_ligament_tension_true_N"] = float(np.nanmax(L["ligament_tension_true"]))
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


#: simulation-only signals a simulated driver may put in Measurements.extras -> log keys
_SIM_EXTRAS = {"theta_true": ("ee_euler_xyz", 3), "foot_q_true": ("foot_q", 2),
               "ligament_tension_true": ("ligament_tension_true", None),
               "interaction_wrench_true": ("interaction_wrench", 6)}

_LOG_KEYS = ("t", "t_meas", "theta_d", "theta", "theta_dot", "lengths", "F_meas", "F_cmd", "F_law", "tau_cmd",
             "tau_int", "f_vert", "K_diag", "stopping", "iteration")


def execute(plan: dict, driver: Driver, platform: Platform, dynamics: PlatformDynamics,
            settings: ExecutionSettings = ExecutionSettings(), limits: SafetyLimits | None = None,
            model=None) -> ExecutionResult:
    """Check the plan against the envelope (raises PlanOutsideEnvelope before any motion), then run it."""
    pd = PlanData.from_plan(plan)
    limits = limits or SafetyLimits.from_platform(platform.geometry)
    envelope = check_envelope(pd, platform, dynamics, limits, settings)
    mode = MODE_SETTINGS[settings.mode]
    ctrl = ImpedanceController(platform, dynamics, ImpedanceParams(vertical_force=settings.vertical_force,
                                                                    outer_period=pd.period,
                                                                    inner_period=pd.period / round(pd.period / 0.00075)),
                               compiled=settings.compiled)
    hold_law = ImpedanceController(platform, dynamics, ctrl.params)
    n = pd.t.size
    if settings.controller == "variable":
        ff = _VariableImpedance(model, pd, settings.variable_eta)
    elif settings.controller == "adaptive":
        ff = _AdaptiveFeedforward(pd.period, settings.adaptive_gain, settings.adaptive_tau, settings.adaptive_lambda)
    elif settings.controller == "ilic":
        ff = _ILIC(n, settings.ilic_beta, settings.ilic_lambda)
    else:
        ff = _Feedforward()
    safety = SafetyMonitor(limits if mode.tracking_checked else _no_tracking(limits), pd.period)
    log = {k: [] for k in _LOG_KEYS}
    sim_log: dict = {}
    stop: SafeStop | None = None
    open_loop = False
    F_last = None
    F_hold = None
    completed = False
    iterations = settings.iterations if settings.controller == "ilic" else 1
    t0 = driver.now()
    m0 = driver.read_sensors()
    theta_start = platform.forward_kinematics(m0.lengths, theta0=pd.theta[0], residual_tol=1e-3)
    ctrl.reset(theta_start)
    safety.prime(m0.forces)
    F_last = np.asarray(m0.forces, float).copy()
    step = 0
    for it in range(iterations):
        for k in range(n):
            t = t0 + step * pd.period
            driver.wait_until(t)
            m = driver.read_sensors()
            th_d = pd.theta[k] if mode.follow_plan else theta_start
            thd_d = pd.theta_dot[k] if mode.follow_plan else np.zeros(3)
            K = mode.stiffness_scale * pd.K[k]
            B = mode.damping_scale * pd.B[k]
            ev = safety.check_sensors(t, m, pd.length_rates[k] if (stop is None and mode.follow_plan) else None)
            cmd = None
            if ev is None and not open_loop:
                if stop is not None:
                    th_d, thd_d = stop.theta_hold, np.zeros(3)
                    K = stop.stiffness(t)
                try:
                    K, B = ff.gains(k, K, B, ctrl.theta, ctrl.theta_dot, thd_d) if stop is None else (K, B)
                    tau_ff = ff.moment(k, t, ctrl.theta, ctrl.theta_dot, th_d, thd_d)
                    if stop is not None:
                        tau_ff = tau_ff * stop.feedforward_scale(t)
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
            if ev is not None and stop is None:
                theta_hold = ctrl.theta.copy()
                stop = SafeStop(t, theta_hold, np.asarray(K, float), settings.ramp_time, settings.hold_fraction,
                                settings.hold_time)
            if ev is not None and ev.kind in SENSOR_KINDS + ("controller",):
                if not open_loop:
                    open_loop = True
                    F_hold = _holding_force(hold_law, platform, stop.theta_hold)
                    F_open0 = F_last.copy()
            if open_loop:
                s = stop.blend(t)
                F_req = (1 - s) * F_open0 + s * F_hold
            elif cmd is not None and (ev is None or stop is not None):
                F_req = cmd.force
            else:
                F_req = F_last
            F_out = safety.limit_command(F_req)
            driver.write_actuator_forces(F_out)
            F_last = F_out
            # ---- log ----
            log["t"].append(t - t0); log["t_meas"].append(m.t - t0); log["theta_d"].append(pd.theta[k] if mode.follow_plan else theta_start)
            log["theta"].append(cmd.theta if cmd is not None else ctrl.theta.copy())
            log["theta_dot"].append(cmd.theta_dot if cmd is not None else ctrl.theta_dot.copy())
            log["lengths"].append(np.asarray(m.lengths)); log["F_meas"].append(np.asarray(m.forces))
            log["F_cmd"].append(F_out); log["F_law"].append(F_req)
            log["tau_cmd"].append(cmd.tau if cmd is not None else np.full(3, np.nan))
            log["tau_int"].append(tau_int if tau_int is not None else np.full(3, np.nan))
            vz = platform.f_kinematics(log["theta"][-1], ctrl.centre)[3].full()[:, 2]
            log["f_vert"].append(float(vz @ np.asarray(m.forces)) if np.all(np.isfinite(m.forces)) else np.nan)
            log["K_diag"].append(np.diag(np.asarray(K, float)).copy())
            log["stopping"].append(stop is not None); log["iteration"].append(it)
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
    if model is not None and len(out["t"]):
        out["ligament_tension"] = ligament_tensions(model, out["theta"], pd.q, out["iteration"], n)
    return ExecutionResult(out, list(safety.events), stop is not None, completed, envelope,
                           {"controller": settings.controller, "mode": settings.mode, "iterations": iterations,
                            "vertical_force_N": settings.vertical_force, "control_period_s": pd.period})


def _no_tracking(limits: SafetyLimits) -> SafetyLimits:
    import dataclasses
    return dataclasses.replace(limits, tracking_error_max=1e3)


def _holding_force(law: ImpedanceController, platform: Platform, theta) -> np.ndarray:
    """Gravity compensation and the vertical force at the hold pose, no stiffness (open-loop hold)."""
    law.reset(theta)
    cmd = law.step(platform.lengths(theta), theta, stiffness=np.zeros((3, 3)), damping=np.zeros((3, 3)))
    return cmd.force


def ligament_tensions(model, theta, q_plan, iteration, n_plan) -> np.ndarray:
    """Ligament tensions in the model at the measured foot orientation: q from the orientation by
    Gauss-Newton on the model's foot kinematics (warm start: the planned q), then f_static."""
    from optimize.plan import FootKinematics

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
