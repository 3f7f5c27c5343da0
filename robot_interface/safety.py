"""The safety layer, run every control period before a command reaches the driver.

Checks (each violation is a :class:`SafetyEvent` with time, kind and reason):

* ``nan``          non-finite sensor values;
* ``timeout``      the newest sample is older than ``sensor_timeout`` (watchdog; dropouts);
* ``stuck``        a channel bit-for-bit constant for ``stuck_samples`` samples while it is
                   expected to change (the plan moves that actuator, or the other load cells move);
* ``stroke``       an actuator length outside its stroke (less a margin);
* ``range``        the orientation outside the allowed range;
* ``tracking``     the orientation further than ``tracking_error_max`` from the plan (spasm, blocked);
* ``velocity``     orientation rate or actuator speed above its limit;
* ``force``        a measured actuator force above ``force_max``;
* ``moment``       the interaction moment above ``moment_max``;
* ``saturation``   the actuators do not deliver the command (|F_meas - F_cmd| above
                   ``force_error_max`` for ``saturation_time``);
* ``fk``           the forward kinematics does not reproduce the lengths;
* ``robot``        the robot reports its own compliant hold or a fault while the run is on
                   (Driver.fault: e.g. its link watchdog fired); the executor stops open loop;
* ``tension``      a ligament tension of the executor's estimate (robot_interface.foot_pose) above
                   ``ligament_tension_max`` less the margin that covers the estimate's error.

Commands are always clipped to ``force_max`` and rate limited (``force_rate_max``) so no command
ever exceeds a limit. A violation starts a :class:`SafeStop`: the stiffness ramps smoothly to a
compliant hold at the current (or last valid) pose over ``ramp_time``, the force command never
drops instantly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from anklecore.errors import AnkleRehabError, require_finite

SENSOR_KINDS = ("nan", "timeout", "stuck", "fk")


@dataclass(frozen=True)
class SafetyLimits:
    """Limits (SI, radians). ``theta_min``/``theta_max``: allowed orientation (XYZ Euler)."""

    force_max: float = 2000.0
    force_rate_max: float = 20000.0          # N/s on each command
    length_min: np.ndarray = field(default_factory=lambda: np.full(4, 0.3625))
    length_max: np.ndarray = field(default_factory=lambda: np.full(4, 0.4625))
    stroke_margin: float = 0.002
    speed_max: float = 0.066                 # m/s (actuator top speed)
    omega_max: float = 2.0                   # rad/s
    theta_min: np.ndarray = field(default_factory=lambda: np.radians([-40.0, -30.0, -45.0]))
    theta_max: np.ndarray = field(default_factory=lambda: np.radians([45.0, 30.0, 45.0]))
    tracking_error_max: float = math.radians(25.0)
    moment_max: float = 40.0                 # N m, generalised interaction moment
    force_error_max: float = 30.0            # N (the inner loop tracks within a few N)
    saturation_time: float = 0.1             # s
    sensor_timeout: float = 0.05             # s
    stuck_samples: int = 25
    stuck_expected_change: float = 1e-5      # m (lengths) over the window
    stuck_force_change: float = 2.0          # N (other load cells) over the window
    velocity_cutoff_hz: float = 5.0          # the rate limits act on motion, not on sensor noise
    #: N, ligament tension limit (None: the model's F_thres, data/model.yaml ligament_force_cap_N,
    #: thesis 5.2.1: close to the largest failure load in Funk et al. 2000)
    ligament_tension_max: float | None = None

    def __post_init__(self):
        for name in ("length_min", "length_max", "theta_min", "theta_max"):
            v = np.array(getattr(self, name), dtype=float).ravel()
            if not np.all(np.isfinite(v)):
                raise AnkleRehabError(f"SafetyLimits.{name}: must be finite, got {v.tolist()}")
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        for name in ("force_max", "force_rate_max", "speed_max", "omega_max", "tracking_error_max", "moment_max",
                     "force_error_max", "saturation_time", "sensor_timeout"):
            require_finite(f"SafetyLimits.{name}", getattr(self, name), low=1e-9)
        if self.ligament_tension_max is not None:
            require_finite("SafetyLimits.ligament_tension_max", self.ligament_tension_max, low=1.0, high=5000.0, unit=" N")
        if np.any(self.length_max <= self.length_min) or np.any(self.theta_max <= self.theta_min):
            raise AnkleRehabError("SafetyLimits: every maximum must exceed its minimum")
        if not (isinstance(self.stuck_samples, int) and self.stuck_samples >= 2):
            raise AnkleRehabError(f"SafetyLimits.stuck_samples = {self.stuck_samples!r}: need an integer >= 2")

    @classmethod
    def from_platform(cls, geometry, **overrides) -> "SafetyLimits":
        kw = dict(force_max=geometry.force_max, length_min=geometry.length_min, length_max=geometry.length_max,
                  speed_max=geometry.speed_max)
        kw.update(overrides)
        return cls(**kw)


@dataclass(frozen=True)
class SafetyEvent:
    t: float
    kind: str
    reason: str

    def as_dict(self) -> dict:
        return {"time": self.t, "kind": self.kind, "reason": self.reason}


class SafetyMonitor:
    """Stateful per-period checks. :meth:`check_sensors` before the control law (sensor health),
    :meth:`check_state` after it (limits on the estimated state), :meth:`limit_command` on the
    outgoing command. Events accumulate in :attr:`events`."""

    def __init__(self, limits: SafetyLimits, period: float):
        self.limits = limits
        self.period = require_finite("period", period, low=1e-6, unit=" s")
        self.events: list[SafetyEvent] = []
        n = limits.length_min.shape[0]
        self._hist_L: list[np.ndarray] = []
        self._hist_F: list[np.ndarray] = []
        self._hist_t: list[float] = []
        self._sat_since: float | None = None
        self._last_cmd: np.ndarray | None = None
        self._n = n
        self._w = None
        self._alpha = math.exp(-2 * math.pi * limits.velocity_cutoff_hz * self.period)

    def _event(self, t, kind, reason) -> SafetyEvent:
        ev = SafetyEvent(float(t), kind, reason)
        self.events.append(ev)
        return ev

    # ---- sensors -------------------------------------------------------------------------------
    def check_sensors(self, now: float, m, expected_length_rate=None) -> SafetyEvent | None:
        lim = self.limits
        L, F = np.asarray(m.lengths, float), np.asarray(m.forces, float)
        for name, arr in (("lengths", L), ("forces", F)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                return self._event(now, "nan", f"{name}[{int(bad[0])}] = {arr[bad[0]]} (actuator {int(bad[0]) + 1}): "
                                               f"non-finite sensor value")
        age = now - m.t
        if age > lim.sensor_timeout:
            return self._event(now, "timeout", f"newest sensor sample is {age * 1e3:.1f} ms old, more than the "
                                               f"watchdog limit {lim.sensor_timeout * 1e3:.1f} ms")
        if not self._hist_t or m.t != self._hist_t[-1]:
            self._hist_t.append(m.t); self._hist_L.append(L.copy()); self._hist_F.append(F.copy())
            if len(self._hist_t) > lim.stuck_samples:
                del self._hist_t[0], self._hist_L[0], self._hist_F[0]
        if len(self._hist_t) == lim.stuck_samples:
            HL, HF = np.array(self._hist_L), np.array(self._hist_F)
            span = self._hist_t[-1] - self._hist_t[0]
            const_L = np.all(HL == HL[0], axis=0)
            if expected_length_rate is not None:
                expect = np.abs(np.asarray(expected_length_rate, float)) * span > lim.stuck_expected_change
            else:   # others moving
                moved = np.ptp(HL, axis=0) > lim.stuck_expected_change
                expect = np.array([moved[np.arange(self._n) != i].any() for i in range(self._n)])
            hit = np.flatnonzero(const_L & expect)
            if hit.size:
                i = int(hit[0])
                return self._event(now, "stuck", f"length sensor of actuator {i + 1} stuck at {HL[0, i]:.6f} m for "
                                                 f"{lim.stuck_samples} samples ({span * 1e3:.0f} ms) while it should move")
            const_F = np.all(HF == HF[0], axis=0)
            movedF = np.ptp(HF, axis=0) > lim.stuck_force_change
            hitF = [i for i in range(self._n) if const_F[i] and movedF[np.arange(self._n) != i].any()]
            if hitF:
                i = hitF[0]
                return self._event(now, "stuck", f"load cell of actuator {i + 1} stuck at {HF[0, i]:.3f} N for "
                                                 f"{lim.stuck_samples} samples while the others change")
        return None

    # ---- state ---------------------------------------------------------------------------------
    def check_state(self, now: float, m, theta, theta_dot, theta_d, J, tau_interaction, F_cmd) -> SafetyEvent | None:
        lim = self.limits
        L, F = np.asarray(m.lengths, float), np.asarray(m.forces, float)
        lo, hi = lim.length_min + lim.stroke_margin, lim.length_max - lim.stroke_margin
        bad = np.flatnonzero((L < lo) | (L > hi))
        if bad.size:
            i = int(bad[0])
            return self._event(now, "stroke", f"actuator {i + 1} length {L[i]:.4f} m is outside [{lo[i]:.4f}, "
                                              f"{hi[i]:.4f}] m (stroke less {lim.stroke_margin * 1e3:.0f} mm margin)")
        th = np.asarray(theta, float)
        bad = np.flatnonzero((th < lim.theta_min) | (th > lim.theta_max))
        if bad.size:
            i = int(bad[0])
            return self._event(now, "range", f"orientation {'xyz'[i]} = {math.degrees(th[i]):.1f} deg is outside "
                                             f"[{math.degrees(lim.theta_min[i]):.1f}, {math.degrees(lim.theta_max[i]):.1f}] deg")
        err = np.asarray(theta_d, float) - th
        i = int(np.argmax(np.abs(err)))
        if abs(err[i]) > lim.tracking_error_max:
            return self._event(now, "tracking", f"orientation {'xyz'[i]} is {math.degrees(err[i]):+.1f} deg from the plan, "
                                                f"more than {math.degrees(lim.tracking_error_max):.1f} deg "
                                                f"(patient resisting or motion blocked)")
        w_in = np.asarray(theta_dot, float)
        self._w = w_in.copy() if self._w is None else self._alpha * self._w + (1 - self._alpha) * w_in
        w = self._w
        i = int(np.argmax(np.abs(w)))
        if abs(w[i]) > lim.omega_max:
            return self._event(now, "velocity", f"orientation rate {'xyz'[i]} = {w[i]:+.2f} rad/s exceeds {lim.omega_max:.2f} rad/s")
        ldot = np.asarray(J, float) @ w
        i = int(np.argmax(np.abs(ldot)))
        if abs(ldot[i]) > lim.speed_max:
            return self._event(now, "velocity", f"actuator {i + 1} speed {ldot[i]:+.3f} m/s exceeds {lim.speed_max:.3f} m/s")
        i = int(np.argmax(np.abs(F)))
        if abs(F[i]) > lim.force_max:
            return self._event(now, "force", f"actuator {i + 1} force {F[i]:.1f} N exceeds {lim.force_max:.0f} N")
        tau = np.asarray(tau_interaction, float)
        i = int(np.argmax(np.abs(tau)))
        if abs(tau[i]) > lim.moment_max:
            return self._event(now, "moment", f"interaction moment {'xyz'[i]} = {tau[i]:+.1f} N m exceeds {lim.moment_max:.1f} N m")
        if F_cmd is not None:
            e = np.abs(F - np.asarray(F_cmd, float))
            if np.max(e) > lim.force_error_max:
                self._sat_since = now if self._sat_since is None else self._sat_since
                if now - self._sat_since >= lim.saturation_time:
                    i = int(np.argmax(e))
                    return self._event(now, "saturation", f"actuator {i + 1} delivers {F[i]:.1f} N against a command of "
                                                          f"{F_cmd[i]:.1f} N for {(now - self._sat_since) * 1e3:.0f} ms "
                                                          f"(saturated or failing)")
            else:
                self._sat_since = None
        return None

    def check_ligament_tension(self, now: float, tensions, enforced_at: float, names, limit: float,
                               margin: float) -> SafetyEvent | None:
        """A ``tension`` event when an estimated ligament tension exceeds ``enforced_at`` (the limit
        less the margin that covers the estimate's error)."""
        t = np.asarray(tensions, float)
        if not t.size or not np.all(np.isfinite(t)) or np.max(t) <= enforced_at:
            return None
        i = int(np.argmax(t))
        return self._event(now, "tension", f"ligament {names[i]} tension {t[i]:.1f} N (estimated) exceeds "
                                           f"{enforced_at:.1f} N (limit {limit:.0f} N less {margin:.0f} N margin "
                                           f"for the estimate's error)")

    # ---- commands ------------------------------------------------------------------------------
    def limit_command(self, F) -> np.ndarray:
        """Clip to force_max and rate limit against the previous command."""
        lim = self.limits
        F = np.clip(np.asarray(F, float), -lim.force_max, lim.force_max)
        if self._last_cmd is not None:
            d = lim.force_rate_max * self.period
            F = np.clip(F, self._last_cmd - d, self._last_cmd + d)
        self._last_cmd = F.copy()
        return F

    def prime(self, F) -> None:
        """Start the rate limiter from the force the robot already applies."""
        self._last_cmd = np.asarray(F, float).copy()


@dataclass(frozen=True)
class SafeStop:
    """Ramp to a compliant hold: the stiffness goes smoothly (cosine) from its value at the stop
    to ``hold_fraction`` of it over ``ramp_time``, the desired orientation is frozen at the hold
    pose, the feed-forward moment fades out, damping and gravity compensation stay."""

    t_start: float
    theta_hold: np.ndarray
    K_start: np.ndarray
    ramp_time: float = 0.5
    hold_fraction: float = 0.3
    hold_time: float = 0.3

    def blend(self, t: float) -> float:
        s = min(max((t - self.t_start) / self.ramp_time, 0.0), 1.0)
        return 0.5 - 0.5 * math.cos(math.pi * s)

    def stiffness(self, t: float) -> np.ndarray:
        return (1.0 - (1.0 - self.hold_fraction) * self.blend(t)) * np.asarray(self.K_start)

    def feedforward_scale(self, t: float) -> float:
        return 1.0 - self.blend(t)

    def done(self, t: float) -> bool:
        return t >= self.t_start + self.ramp_time + self.hold_time
