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
import time as _time
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from anklerehab.errors import AnkleRehabError, require_finite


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
