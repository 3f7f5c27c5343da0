"""The robot driver interface: what the plan executor needs from a robot, real or simulated.

A real robot implements :class:`Driver` (read the potentiometers and load cells, write the
actuator force commands to its embedded inner force loop, keep the clock, go to its own compliant
hold). :class:`SimulatedRobot` implements it over a plant with ``reset(...)`` and
``step(actuator_forces) -> measurements`` for one control period (the coupled Exudyn plant of
``robot_interface.plant``, or any object with that interface). :class:`FaultInjectingDriver` wraps
any driver and injects sensor and actuator faults for testing the safety layer. The executor never
knows which one it drives.

Signs: forces positive in compression (pushing the platform away from the base), lengths in m,
time in s.
"""
from __future__ import annotations

import abc
import collections
import math
import time as _time
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from anklecore.errors import AnkleRehabError, require_finite


def _vec(a) -> np.ndarray:
    v = np.array(a, dtype=float).ravel()
    v.setflags(write=False)
    return v


@dataclass(frozen=True)
class Measurements:
    """One sensor sample. ``t``: when it was taken (driver clock, s); ``lengths``: actuator
    lengths (m); ``forces``: load-cell forces (N, compression positive); ``inclinometer``: (pitch,
    roll) in the ZXY convention (rad) or None when no new inclinometer sample arrived; ``extras``:
    simulation-only signals (true orientation, ligament tensions, ...), never used for control."""

    t: float
    lengths: np.ndarray
    forces: np.ndarray
    inclinometer: np.ndarray | None = None
    extras: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "t", float(self.t))
        object.__setattr__(self, "lengths", _vec(self.lengths))
        object.__setattr__(self, "forces", _vec(self.forces))
        if self.inclinometer is not None:
            object.__setattr__(self, "inclinometer", _vec(self.inclinometer))
        object.__setattr__(self, "extras", dict(self.extras))

    _KEYS = {"t": ("t", "time", "time_s", "timestamp"),
             "lengths": ("lengths", "actuator_lengths", "actuator_lengths_m", "l"),
             "forces": ("forces", "load_cell_forces", "load_cell_forces_N", "actuator_forces", "actuator_forces_N", "F"),
             "inclinometer": ("inclinometer", "inclinometer_rad")}

    @classmethod
    def from_any(cls, obj, t: float | None = None) -> "Measurements":
        """From a Measurements, a mapping or an object with attributes named as in the plant
        (``lengths``/``actuator_lengths``, ``forces``/``load_cell_forces``, ``t``/``time``)."""
        if isinstance(obj, Measurements):
            return obj if t is None else replace(obj, t=t)
        get = (lambda k: obj.get(k)) if isinstance(obj, Mapping) else (lambda k: getattr(obj, k, None))
        found = {}
        for name, keys in cls._KEYS.items():
            for k in keys:
                v = get(k)
                if v is not None:
                    found[name] = v
                    break
        missing = [k for k in ("lengths", "forces") if k not in found]
        if missing:
            raise AnkleRehabError(f"plant measurements: missing {missing}; expected one of "
                                  f"{[cls._KEYS[k] for k in missing]}")
        if t is not None:
            found["t"] = t
        if "t" not in found:
            raise AnkleRehabError("plant measurements: no time stamp (t/time/time_s) and none given")
        used = {k for keys in cls._KEYS.values() for k in keys}
        items = obj.items() if isinstance(obj, Mapping) else vars(obj).items() if hasattr(obj, "__dict__") else ()
        extras = {k: v for k, v in items if k not in used and not k.startswith("_")}
        return cls(found["t"], found["lengths"], found["forces"], found.get("inclinometer"), extras)


class Driver(abc.ABC):
    """The robot as the executor sees it."""

    #: number of actuators
    n_actuators: int = 4

    @abc.abstractmethod
    def read_sensors(self) -> Measurements:
        """The latest sensor sample (may be older than ``now()``: the safety layer checks it)."""

    @abc.abstractmethod
    def write_actuator_forces(self, forces) -> None:
        """Send the actuator force commands (N) to the inner force loop; held until the next write."""

    @abc.abstractmethod
    def now(self) -> float:
        """The driver clock (s)."""

    @abc.abstractmethod
    def wait_until(self, t: float) -> None:
        """Block until the clock reaches ``t`` (a simulation advances the plant to it)."""

    @abc.abstractmethod
    def safe_hold(self) -> None:
        """Engage the robot's own compliant hold (after the executor's ramp); later writes are ignored."""

    def close(self) -> None:  # noqa: B027  (optional)
        """Release the hardware."""

    def fault(self) -> str | None:
        """What the robot itself reports as wrong (its own hold or fault while a run is on), or None.
        The executor turns it into a safe stop (event kind ``robot``)."""
        return None


class SimulatedRobot(Driver):
    """A :class:`Driver` over a plant: ``plant.reset(**reset_kwargs)`` (may return the first
    measurements, else ``plant.measure()`` is used), ``plant.step(actuator_forces)`` advances one
    ``control_period`` and returns the measurements at its end. The clock is simulated time."""

    def __init__(self, plant, control_period: float = 0.003, reset_kwargs: Mapping | None = None,
                 n_actuators: int = 4):
        self.plant = plant
        self.control_period = require_finite("control_period", control_period, low=1e-5, high=1.0, unit=" s")
        self.n_actuators = int(n_actuators)
        first = plant.reset(**dict(reset_kwargs or {}))
        if first is None:
            first = plant.measure()
        self._t = 0.0
        self._meas = Measurements.from_any(first, t=0.0)
        self._cmd = np.zeros(self.n_actuators)
        self.held = False
        self.steps = 0

    def read_sensors(self) -> Measurements:
        return self._meas

    def write_actuator_forces(self, forces) -> None:
        f = np.asarray(forces, dtype=float).ravel()
        if f.shape != (self.n_actuators,):
            raise AnkleRehabError(f"write_actuator_forces: expected {self.n_actuators} forces (N), got shape {f.shape}")
        if not self.held:
            self._cmd = f.copy()

    def now(self) -> float:
        return self._t

    def wait_until(self, t: float) -> None:
        # ZOH of the last command over whole control periods
        while self._t + 0.5 * self.control_period <= t:
            out = self.plant.step(self._cmd.copy())
            self._t += self.control_period
            self.steps += 1
            if out is None:
                out = self.plant.measure()
            if isinstance(out, Mapping) and out.get("stopped"):
                # a plant in its own safe stop (stroke, solver) sends no new samples: the
                # executor's watchdog sees them age and stops safely
                continue
            self._meas = Measurements.from_any(out, t=self._t)

    def safe_hold(self) -> None:
        # the simulated robot's hold keeps the last (already ramped) command
        self.held = True


@dataclass(frozen=True)
class FaultSpec:
    """Faults to inject (all off by default). Times in s of the driver clock.

    * ``dropout``: (t_start, t_end): no new samples (the last one is returned again);
    * ``stuck``: (t_start, "lengths"|"forces", channel): that channel frozen from t_start;
    * ``noise_scale``: Gaussian noise of ``noise_scale`` x (``length_noise_m``, ``force_noise_N``);
    * ``latency``: samples delivered this much later (s);
    * ``saturation_N``: the actuators deliver at most this force (commands clipped);
    * ``nan``: (t_start, "lengths"|"forces", channel): NaN in that channel from t_start.
    """

    dropout: tuple[float, float] | None = None
    stuck: tuple[float, str, int] | None = None
    noise_scale: float = 0.0
    length_noise_m: float = 1e-5
    force_noise_N: float = 1.0
    latency: float = 0.0
    saturation_N: float | None = None
    nan: tuple[float, str, int] | None = None
    seed: int = 0


class FaultInjectingDriver(Driver):
    """Wraps a driver and corrupts what the executor reads and writes according to a FaultSpec."""

    def __init__(self, inner: Driver, faults: FaultSpec):
        self.inner, self.faults = inner, faults
        self.n_actuators = inner.n_actuators
        self._rng = np.random.default_rng(faults.seed)
        self._history: collections.deque = collections.deque()
        self._last: Measurements | None = None
        self._frozen: dict[str, float] = {}

    def _corrupt(self, m: Measurements) -> Measurements:
        f = self.faults
        L, F = np.array(m.lengths), np.array(m.forces)
        if f.noise_scale > 0:
            L = L + self._rng.normal(0.0, f.noise_scale * f.length_noise_m, L.shape)
            F = F + self._rng.normal(0.0, f.noise_scale * f.force_noise_N, F.shape)
        for spec, kind in ((f.stuck, "stuck"), (f.nan, "nan")):
            if spec is not None and m.t >= spec[0]:
                arr = L if spec[1] == "lengths" else F
                if kind == "nan":
                    arr[spec[2]] = np.nan
                else:
                    key = f"{spec[1]}{spec[2]}"
                    self._frozen.setdefault(key, float(arr[spec[2]]))
                    arr[spec[2]] = self._frozen[key]
        return replace(m, lengths=L, forces=F)

    def read_sensors(self) -> Measurements:
        f = self.faults
        now = self.inner.now()
        m = self.inner.read_sensors()
        if not self._history or self._history[-1][0].t != m.t:
            self._history.append((m, self._corrupt(m)))
        # latency: the newest sample at least `latency` old
        chosen = None
        for raw, bad in self._history:
            if raw.t <= now - f.latency + 1e-12:
                chosen = bad
        while len(self._history) > 1 and self._history[1][0].t <= now - f.latency + 1e-12:
            self._history.popleft()
        if chosen is None:
            chosen = self._last if self._last is not None else self._history[0][1]
        if f.dropout is not None and f.dropout[0] <= now < f.dropout[1] and self._last is not None:
            chosen = self._last
        self._last = chosen
        return chosen

    def write_actuator_forces(self, forces) -> None:
        f = np.asarray(forces, dtype=float)
        if self.faults.saturation_N is not None:
            f = np.clip(f, -self.faults.saturation_N, self.faults.saturation_N)
        self.inner.write_actuator_forces(f)

    def now(self) -> float:
        return self.inner.now()

    def wait_until(self, t: float) -> None:
        self.inner.wait_until(t)

    def safe_hold(self) -> None:
        self.inner.safe_hold()

    def close(self) -> None:
        self.inner.close()

    def fault(self) -> str | None:
        return self.inner.fault()


class WallClock:
    """Monotonic wall clock for real drivers: ``now()`` and a sleeping ``wait_until``."""

    def __init__(self):
        self._t0 = _time.monotonic()

    def now(self) -> float:
        return _time.monotonic() - self._t0

    def wait_until(self, t: float) -> None:
        while True:
            dt = t - self.now()
            if dt <= 0:
                return
            _time.sleep(min(dt, 0.001))


class InnerForceLoopPlant:
    """The robot's embedded inner force loop around a plant that is driven by actuator (motor) forces.

    The coupled Exudyn plant (``robot_interface.plant.CoupledPlant``) takes the force the motor puts
    on the rod; with the ~400 kg reflected actuator mass and the stiff load cell (Table C.1) that
    force is NOT what the load cell measures, so the executor's force commands must go through the
    Ch 7 MIMO PD force law at T = 0.75 ms, as on the robot. This class is that embedded loop:
    ``step(F_c)`` runs ``control_period / T`` inner periods of

        i_c = MimoForceController.step(F_c, F_load_cell)   (7.50, 7.65)
        i   = first-order current lag tau_lp (assumed, data/actuators.yaml), clipped at the amplifier limit
        F_act = K_t K_a i  -> plant.step(F_act) for one inner period

    with the gain matrix set once per outer period from the robot's OWN pose estimate (forward
    kinematics of the measured lengths about the nominal centre; the true pose is never used).
    ``reset()`` / ``step()`` / ``measure()`` give mappings with ``time``, ``lengths``,
    ``load_cell_forces`` and simulation-only extras (true EE and foot orientation, joint angles,
    strap wrench, ligament tensions). When the plant enters its own safe stop (stroke, solver) the
    loop stops stepping it and ``measure()`` keeps returning the last sample with ``stopped`` set;
    the plant's events are in :attr:`plant_events`.
    """

    def __init__(self, plant, platform, hardware=None, timing=None, schedule=None, M_e0=None,
                 control_period: float = 0.003, q0=None, current_limit_A: float | None = None):
        from robot_interface.actuators import default_actuator_data
        from robot_interface.force_control import MimoForceController
        from robot_interface.impedance import thesis_inner_schedule

        self.plant, self.platform = plant, platform
        data = getattr(plant, "actuator_data", None) or default_actuator_data()
        self.hw = hardware or data.hardware
        self.timing = timing or data.timing
        ratio = control_period / self.timing.T
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise AnkleRehabError(f"InnerForceLoopPlant: control_period {control_period:g} s must be a whole number "
                                  f"of inner periods T = {self.timing.T:g} s")
        self.n_inner = int(round(ratio))
        self.control_period = float(control_period)
        # Sec 8.5: the proposed Ch 7 gains at 75 %, M_e0 of Table C.1
        M_e0 = default_actuator_data().environment.M if M_e0 is None else np.asarray(M_e0, float)
        self.inner = MimoForceController(self.hw, self.timing, schedule or thesis_inner_schedule(), M_e0)
        self.KtKa = float(self.hw.KtKa)
        force_max = float(platform.geometry.force_max)
        # the amplifier's current limit: the motor can never push the rod harder than the rated force
        self.current_limit = force_max / self.KtKa if current_limit_A is None else float(current_limit_A)
        self._lag = math.exp(-self.timing.T / self.timing.tau_lp) if self.timing.tau_lp > 0 else 0.0
        self.q0 = q0
        self.plant_events: list = []
        self._i = np.zeros(4)
        self._raw: dict = {}
        self._theta = np.zeros(3)
        self.stopped = False

    def reset(self):
        raw = self.plant.reset(self.q0, control_period=self.timing.T)
        self._take(raw)
        self.inner.reset(self._raw["load_cell_force"])
        self._i = np.asarray(self._raw["load_cell_force"], float) / self.KtKa
        self._theta = np.asarray(self._raw.get("ee_euler_xyz", np.zeros(3)), float).copy()
        self._theta = self._robot_pose()
        self.stopped = False
        self.plant_events = []
        return self.measure()

    def _take(self, raw) -> None:
        self._raw = dict(raw)
        if hasattr(self.plant, "element_forces"):
            n_lig = getattr(getattr(self.plant, "model", None), "n_lig", None)
            f = np.asarray(self.plant.element_forces(), float)
            self._raw["ligament_tension_true"] = f[:n_lig] if n_lig is not None else f

    def _robot_pose(self) -> np.ndarray:
        try:
            return self.platform.forward_kinematics(self._raw["actuator_length"], theta0=self._theta, residual_tol=5e-3)
        except AnkleRehabError:
            return self._theta      # keep the last estimate; the executor's own FK check reports it

    def measure(self) -> dict:
        r = self._raw
        out = {"time": float(r["time"]), "lengths": np.array(r["actuator_length"], float),
               "load_cell_forces": np.array(r["load_cell_force"], float), "stopped": self.stopped}
        for k in ("ee_euler_xyz", "foot_euler_xyz", "foot_q", "interaction_wrench", "actuator_velocity",
                  "ligament_tension_true"):
            if k in r:
                out[k] = np.array(r[k], float)
        out["motor_force"] = self.KtKa * self._i
        return out

    def step(self, forces) -> dict:
        if self.stopped:
            return self.measure()
        F_c = np.asarray(forces, float).ravel()
        th = self._robot_pose()
        self._theta = th
        self.inner.set_configuration(self.platform.jacobian(th), th)
        i_c = np.empty(4)
        for _ in range(self.n_inner):
            self.inner.step(F_c, np.asarray(self._raw["load_cell_force"], float), out=i_c)
            self._i = self._lag * self._i + (1.0 - self._lag) * np.clip(i_c, -self.current_limit, self.current_limit)
            raw = self.plant.step(self.KtKa * self._i)
            self._take(raw)
            if raw.get("stopped") or getattr(self.plant, "stopped", False):
                self.stopped = True
                self.plant_events = list(getattr(self.plant, "safety_events", []))
                break
        return self.measure()
