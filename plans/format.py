"""Versioned exercise plans: the trajectory a robot executes, with units and provenance.

A plan is plain JSON data (a dict) with

- ``schema`` / ``version``: ``anklerehab.exercise_plan`` / 1;
- ``trajectory``: samples at the robot's control period (default 3 ms, the outer impedance loop of
  thesis Ch 8) of the joint angles q = (theta_a, theta_s) and their rates, the foot's XYZ Euler
  angles and rates, the platform's XYZ Euler angles, and the actuator lengths and velocities from
  the platform's inverse kinematics;
- ``impedance_schedule``: robot stiffness and damping per segment;
- ``limits``: the limits it was planned under;
- ``provenance``: who made it (user, host, UTC date: ``created``), package version, model data
  hash, weights, solver statistics;
- ``content_sha256``: a hash of everything else (but the signature), so an edited plan is refused
  on loading;
- ``signature`` (optional): an HMAC of all of it with a key of the robot station
  (:mod:`plans.signing`), which ``anklerehab execute`` checks before any motion.

SI units and radians throughout; ``units`` names the unit of every channel.
"""
from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence

import jsonschema
import numpy as np
from numpy.typing import ArrayLike

from anklecore import __version__
from anklecore.errors import AnkleRehabError, DataFileError
from anklecore.io import read_text, write_json_atomic
from biomech.kinematics import FootKinematics

PLAN_SCHEMA_NAME = "anklerehab.exercise_plan"
PLAN_VERSION = 1
DEFAULT_CONTROL_PERIOD_S = 0.003  # thesis Ch 8: outer impedance loop at 3 ms
# thesis Ch 8.5 task-space impedance (isotropic): K_d = 10 Nm/rad, B_d = 2 Nms/rad
DEFAULT_STIFFNESS_NM_PER_RAD = 10.0
DEFAULT_DAMPING_NMS_PER_RAD = 2.0
IK_TOLERANCE_M = 1e-6

#: Bounds of the robot impedance a plan may ask for, on the eigenvalues of the symmetric stiffness K
#: and damping B of every segment. Both must be positive definite: along a direction of negative
#: stiffness the robot pushes the foot away from the plan, negative damping feeds energy into the
#: motion (not passive; issue 15's re-hashed plan with negative diagonals drove the robot unstable).
#: K <= 1000 N m/rad: 100 x the thesis's K_d = 10 N m/rad (Ch 8.5), and the largest the passive
#: range-of-motion assessment allows (robot_interface.assessment); what the platform can deliver at
#: each pose is the executor's moment-capacity check on top.
STIFFNESS_MAX_NM_PER_RAD = 1000.0
#: B <= 15 N m s/rad: a damper sampled at period T on an inertia I damps only while B T / I < 2; the
#: platform's smallest rotational inertia about the centre is ~0.025 kg m^2 (data/platform.yaml,
#: PlatformDynamics.mass_matrix at neutral), so 2 I / T = 16 N m s/rad at the default T = 3 ms (the
#: foot's inertia adds margin). 7.5 x the thesis's B_d = 2 N m s/rad.
DAMPING_MAX_NMS_PER_RAD = 15.0
#: a matrix counts as symmetric when |M - M^T| <= SYMMETRY_RTOL x max|M| (JSON keeps floats exactly)
SYMMETRY_RTOL = 1e-9
#: control periods a plan may have: from the robot's 0.75 ms inner force loop (the outer loop cannot
#: run faster; robot_interface.driver) to 10 ms, where the damping bound above would no longer hold
CONTROL_PERIOD_RANGE_S = (0.00075, 0.01)
#: the longest plan: 10 minutes of exercise (200 000 samples, some 60 MB of JSON, at 3 ms)
PLAN_DURATION_MAX_S = 600.0

UNITS = {
    "time_s": "s",
    "q_rad": "rad",
    "qdot_rad_s": "rad/s",
    "foot_euler_xyz_rad": "rad",
    "foot_euler_xyz_rate_rad_s": "rad/s",
    "platform_euler_xyz_rad": "rad",
    "actuator_lengths_m": "m",
    "actuator_velocities_m_s": "m/s",
    "stiffness": "Nm/rad",
    "damping": "Nms/rad",
}

_num = {"type": "number"}
_vec = {"type": "array", "items": _num}


def _rows(width: int | None = None) -> dict:
    row: dict[str, Any] = {"type": "array", "items": _num}
    if width is not None:
        row.update(minItems=width, maxItems=width)
    return {"type": "array", "items": row, "minItems": 2}


PLAN_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "anklerehab exercise plan",
    "type": "object",
    "required": ["schema", "version", "units", "side", "exercise", "control_period_s", "joint_names",
                 "actuator_names", "trajectory", "impedance_schedule", "limits", "provenance", "content_sha256"],
    "properties": {
        "schema": {"const": PLAN_SCHEMA_NAME},
        "version": {"type": "integer", "minimum": 1},
        "units": {"type": "object", "additionalProperties": {"type": "string"}},
        "side": {"enum": ["right", "left"]},
        "exercise": {
            "type": "object",
            "required": ["type", "method"],
            "properties": {"type": {"type": "string"}, "method": {"type": "string"}},
        },
        "control_period_s": {"type": "number", "exclusiveMinimum": 0},
        "joint_names": {"type": "array", "items": {"type": "string"}, "minItems": 2, "maxItems": 2},
        "actuator_names": {"type": "array", "items": {"type": "string"}, "minItems": 1},
        "trajectory": {
            "type": "object",
            "required": ["time_s", "q_rad", "qdot_rad_s", "foot_euler_xyz_rad", "foot_euler_xyz_rate_rad_s",
                         "platform_euler_xyz_rad", "actuator_lengths_m", "actuator_velocities_m_s"],
            "properties": {
                "time_s": {"type": "array", "items": _num, "minItems": 2},
                "q_rad": _rows(2),
                "qdot_rad_s": _rows(2),
                "foot_euler_xyz_rad": _rows(3),
                "foot_euler_xyz_rate_rad_s": _rows(3),
                "platform_euler_xyz_rad": _rows(3),
                "actuator_lengths_m": _rows(),
                "actuator_velocities_m_s": _rows(),
            },
        },
        "impedance_schedule": {
            "type": "array",
            "minItems": 1,
            "items": {
                "type": "object",
                "required": ["t_start_s", "t_end_s", "stiffness_Nm_per_rad", "damping_Nms_per_rad"],
                "properties": {
                    "t_start_s": _num,
                    "t_end_s": _num,
                    "stiffness_Nm_per_rad": {"type": "array", "items": {"type": "array", "items": _num, "minItems": 3, "maxItems": 3}, "minItems": 3, "maxItems": 3},
                    "damping_Nms_per_rad": {"type": "array", "items": {"type": "array", "items": _num, "minItems": 3, "maxItems": 3}, "minItems": 3, "maxItems": 3},
                },
            },
        },
        "limits": {
            "type": "object",
            "required": ["q_lower_rad", "q_upper_rad"],
            "properties": {"q_lower_rad": {**_vec, "minItems": 2, "maxItems": 2},
                           "q_upper_rad": {**_vec, "minItems": 2, "maxItems": 2},
                           "actuator_length_range_m": {**_vec, "minItems": 2, "maxItems": 2},
                           "actuator_speed_max_m_s": {"type": ["number", "null"], "exclusiveMinimum": 0},
                           "ligament_force_max_N": {"type": "object", "additionalProperties": _num}},
        },
        "provenance": {
            "type": "object",
            "required": ["package_version", "model_data_sha256", "weights", "solver"],
            "properties": {
                "package_version": {"type": "string"},
                "model_data_sha256": {"type": "string"},
                "weights": {"type": "object", "additionalProperties": _num},
                "solver": {"type": "object"},
            },
        },
        "content_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "signature": {  # plans.signing
            "type": "object",
            "required": ["algorithm", "key_id", "signer", "signed_at", "fields_sha256", "hmac_sha256"],
            "properties": {
                "algorithm": {"type": "string"},
                "key_id": {"type": "string"},
                "signer": {"type": "string"},
                "signed_at": {"type": "string"},
                "fields_sha256": {"type": "object", "additionalProperties": {"type": "string"}},
                "hmac_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
            },
        },
    },
}


# --- conventions -------------------------------------------------------------------------------
def model_data_hash(model: Any) -> str:
    """A hash of the data defining a model: its parameter names and values, ranges, side, axes and
    interaction point. Two models with the same hash give the same statics."""
    if getattr(model, "data_hash", None):
        return str(model.data_hash)
    h = hashlib.sha256()
    h.update(repr(tuple(model.param_names)).encode())
    for name in ("p_nominal", "q_lower", "q_upper", "x_E0"):
        v = getattr(model, name, None)
        if v is not None:
            h.update(np.ascontiguousarray(np.asarray(v, dtype=float)).tobytes())
    h.update(str(getattr(model, "side", "right")).encode())
    return h.hexdigest()


class PlatformKinematics(Protocol):
    """What a plan needs of the platform the foot is strapped to: actuator lengths and the Jacobian
    dl/dΘ at XYZ Euler angles Θ, the stroke, the top speed. ``robot_interface.platform.Platform``
    is the implementation; the planner receives one from the application, so ``plans`` and
    ``optimize`` never import the robot side."""

    names: tuple[str, ...]
    n_links: int
    length_range: tuple[float, float] | None  # m, the stroke every actuator can reach
    speed_max: float | None  # m/s, the actuators' top speed (None: not known)
    source: str

    def lengths(self, euler: ArrayLike) -> np.ndarray: ...

    def jacobian(self, euler: ArrayLike) -> np.ndarray: ...


# --- building ------------------------------------------------------------------------------------
def resample(t_knots: ArrayLike, q_knots: ArrayLike, qdot_knots: ArrayLike,
             period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite resampling of (t, q, q̇) knots onto a uniform grid of the given period. When
    the duration is not a whole number of periods the motion is slowed by the factor that makes it
    one (less than one period longer), so every sample interval is exactly ``period``."""
    t_knots = np.asarray(t_knots, float)
    T = t_knots[-1] - t_knots[0]
    if not T > 0 or period <= 0:
        raise AnkleRehabError(f"resample: duration {T:g} s and control period {period:g} s must be positive")
    n = max(int(math.ceil(T / period - 1e-9)), 1)
    scale = n * period / T
    t = np.arange(n + 1) * period
    tk = np.minimum(t / scale, T)
    q, qdot = cubic_hermite(t_knots - t_knots[0], np.asarray(q_knots, float), np.asarray(qdot_knots, float), tk)
    return t, q, qdot / scale


def cubic_hermite(t_knots: np.ndarray, y: np.ndarray, dy: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Value and first derivative at ``t`` of the piecewise cubic Hermite interpolant of values ``y``
    and slopes ``dy`` (rows) at increasing ``t_knots``; ``t`` inside the knots' span. The same
    numbers as scipy's CubicHermiteSpline (tests/test_plan.py compares them), without importing
    scipy.interpolate (~0.4 s of the plan command's start)."""
    k = np.clip(np.searchsorted(t_knots, t, side="right") - 1, 0, len(t_knots) - 2)
    h = (t_knots[k + 1] - t_knots[k])[:, None]
    s = ((t - t_knots[k])[:, None]) / h
    y0, y1, m0, m1 = y[k], y[k + 1], dy[k] * h, dy[k + 1] * h
    s2, s3 = s * s, s * s * s
    value = (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * m0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * m1
    slope = ((6 * s2 - 6 * s) * y0 + (3 * s2 - 4 * s + 1) * m0 + (-6 * s2 + 6 * s) * y1 + (3 * s2 - 2 * s) * m1) / h
    return value, slope


def impedance_schedule(boundaries_s: Sequence[float], stiffness: Any = DEFAULT_STIFFNESS_NM_PER_RAD,
                       damping: Any = DEFAULT_DAMPING_NMS_PER_RAD) -> list[dict]:
    """One entry per segment between consecutive boundary times; stiffness and damping are scalars
    (isotropic), 3x3 matrices, or one of those per segment."""
    segs = []
    b = list(boundaries_s)
    for k in range(len(b) - 1):
        K = stiffness[k] if isinstance(stiffness, (list, tuple)) else stiffness
        D = damping[k] if isinstance(damping, (list, tuple)) else damping
        K = np.eye(3) * K if np.ndim(K) == 0 else np.asarray(K, float)
        D = np.eye(3) * D if np.ndim(D) == 0 else np.asarray(D, float)
        segs.append({"t_start_s": float(b[k]), "t_end_s": float(b[k + 1]),
                     "stiffness_Nm_per_rad": K.tolist(), "damping_Nms_per_rad": D.tolist()})
    return segs


def actuator_motion(q: ArrayLike, qdot: ArrayLike, *, model: Any,
                    platform: PlatformKinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(foot Euler angles, their rates, actuator lengths, actuator velocities) along (q, q̇)."""
    foot = FootKinematics.from_model(model)  # biomech.kinematics
    e, edot = foot(np.asarray(q, float).reshape(-1, 2), np.asarray(qdot, float).reshape(-1, 2))
    # the foot is strapped to the platform, whose base frame coincides with G at neutral
    batch = getattr(platform, "evaluate_batch", None)
    if batch is not None:  # one mapped call instead of two per sample (a plan has ~10^3 samples)
        ev = batch(e)
        return e, edot, np.asarray(ev["l"], float), np.einsum("nij,nj->ni", ev["J"], edot)
    L = np.stack([np.asarray(platform.lengths(ei), float).reshape(-1) for ei in e])
    Ldot = np.stack([np.asarray(platform.jacobian(ei), float).reshape(-1, 3) @ edi for ei, edi in zip(e, edot)])
    return e, edot, L, Ldot


def outside_stroke(q: ArrayLike, *, model: Any, platform: PlatformKinematics, what: str = "pose",
                   motion: tuple[np.ndarray, ...] | None = None) -> str | None:
    """None when every pose of q (n x 2) is inside the actuators' stroke, else a message naming the
    first pose outside it, the actuator, its length and the stroke. ``motion``: ``actuator_motion``
    along q if already computed."""
    if platform.length_range is None:
        return None
    lo, hi = platform.length_range
    q = np.asarray(q, float).reshape(-1, 2)
    e, _, L, _ = actuator_motion(q, np.zeros_like(q), model=model, platform=platform) if motion is None else motion
    bad = (L < lo - 1e-9) | (L > hi + 1e-9)
    if not bad.any():
        return None
    k, i = (int(v[0]) for v in np.nonzero(bad))
    return (f"{what} ({np.degrees(q[k, 0]):.1f}, {np.degrees(q[k, 1]):.1f}) deg, foot XYZ Euler "
            f"({', '.join(f'{v:.1f}' for v in np.degrees(e[k]))}) deg: actuator {i + 1} length {L[k, i]:.4f} m is "
            f"outside its stroke [{lo:.4f}, {hi:.4f}] m (the robot's workspace: `anklerehab robot workspace`)")


def build_plan(t: ArrayLike, q: ArrayLike, qdot: ArrayLike, *, model: Any, platform: PlatformKinematics,
               exercise: Mapping, limits: Mapping, weights: Mapping[str, float], solver: Mapping,
               control_period_s: float = DEFAULT_CONTROL_PERIOD_S, impedance: list[dict] | None = None,
               extra_provenance: Mapping | None = None, motion: tuple[np.ndarray, ...] | None = None) -> dict:
    """Assemble a plan from a trajectory already sampled at ``control_period_s``. ``motion``:
    ``actuator_motion(q, qdot)`` if the caller already has it (it is the costly part)."""
    t = np.asarray(t, float)
    q = np.asarray(q, float).reshape(-1, 2)
    qdot = np.asarray(qdot, float).reshape(-1, 2)
    if not (t.shape[0] == q.shape[0] == qdot.shape[0]) or t.shape[0] < 2:
        raise AnkleRehabError(f"plan: time, q and qdot must have the same number (>= 2) of samples, got "
                              f"{t.shape[0]}, {q.shape[0]}, {qdot.shape[0]}")
    e, edot, L, Ldot = actuator_motion(q, qdot, model=model, platform=platform) if motion is None else motion
    lim = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in limits.items()}
    lim.setdefault("q_lower_rad", np.asarray(model.q_lower, float).tolist())
    lim.setdefault("q_upper_rad", np.asarray(model.q_upper, float).tolist())
    if platform.length_range is not None:
        lim.setdefault("actuator_length_range_m", list(platform.length_range))
    speed_max = getattr(platform, "speed_max", None)
    if speed_max is not None:
        lim.setdefault("actuator_speed_max_m_s", float(speed_max))
    plan = {
        "schema": PLAN_SCHEMA_NAME,
        "version": PLAN_VERSION,
        "units": dict(UNITS),
        "side": getattr(model, "side", "right"),
        "exercise": dict(exercise),
        "control_period_s": float(control_period_s),
        "joint_names": ["theta_a", "theta_s"],
        "actuator_names": list(platform.names),
        "trajectory": {
            "time_s": t.tolist(),
            "q_rad": q.tolist(),
            "qdot_rad_s": qdot.tolist(),
            "foot_euler_xyz_rad": e.tolist(),
            "foot_euler_xyz_rate_rad_s": edot.tolist(),
            "platform_euler_xyz_rad": e.tolist(),  # the foot is strapped to the platform
            "actuator_lengths_m": L.tolist(),
            "actuator_velocities_m_s": Ldot.tolist(),
        },
        "impedance_schedule": impedance if impedance is not None else impedance_schedule([t[0], t[-1]]),
        "limits": lim,
        "provenance": {
            "created": created_by(),
            "package_version": __version__,
            "model_data_sha256": model_data_hash(model),
            "platform_source": platform.source,
            "weights": {k: float(v) for k, v in weights.items()},
            "solver": _plain(solver),
            **({k: _plain(v) for k, v in extra_provenance.items()} if extra_provenance else {}),
        },
    }
    plan["content_sha256"] = content_hash(plan)
    check_consistency(plan, "plan", platform=platform)
    return plan


def _plain(obj):
    """Solver statistics and the like as JSON-safe plain data."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return str(obj)


def created_by() -> dict:
    """Who made a plan, where and when: the user and host names (``"unknown"`` where the system
    does not tell) and the UTC date, ISO 8601 to the second."""
    import datetime
    import getpass
    import socket

    try:
        user = getpass.getuser()
    except (KeyError, OSError, ImportError):  # no login name (e.g. a container without passwd entry)
        user = "unknown"
    return {"user": user, "host": socket.gethostname() or "unknown",
            "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


#: the fields not covered by ``content_sha256`` (the hash itself, and the signature of it all)
UNHASHED_FIELDS = ("content_sha256", "signature")


def content_hash(plan: Mapping) -> str:
    body = {k: v for k, v in plan.items() if k not in UNHASHED_FIELDS}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def first_non_finite(data: Any, path: str = "") -> tuple[str, str] | None:
    """(field path, value) of the first number in JSON data that is not a finite float (NaN,
    Infinity, or an integer beyond the float range such as 10**400), or None."""
    stack = [(path, data)]
    while stack:
        where, v = stack.pop()
        if isinstance(v, bool) or v is None or isinstance(v, str):
            continue
        if isinstance(v, float):
            if not math.isfinite(v):
                return where or "(top level)", repr(v)
        elif isinstance(v, int):
            if abs(v) > 1e308:
                digits = str(abs(v))
                return where or "(top level)", f"{'-' if v < 0 else ''}{digits[:6]}... ({len(digits)} digits)"
        elif isinstance(v, Mapping):
            stack.extend((f"{where}/{k}" if where else str(k), w) for k, w in reversed(list(v.items())))
        elif isinstance(v, (list, tuple)):
            stack.extend((f"{where}/{i}" if where else str(i), w) for i, w in reversed(list(enumerate(v))))
    return None


# --- saving and loading --------------------------------------------------------------------------
def save_plan(plan: Mapping, path: str | os.PathLike) -> Path:
    """Write a plan atomically (after re-checking its hash, so nothing inconsistent is written)."""
    if plan.get("content_sha256") != content_hash(plan):
        raise AnkleRehabError("plan: content hash does not match its content; refusing to write it")
    write_json_atomic(path, plan)
    return Path(path)


def load_plan(path: str | os.PathLike, platform: PlatformKinematics | None = None) -> dict:
    """Read and check a plan: JSON, schema name and version, JSON schema, content hash, then
    consistency (time, sizes, limits, rates, actuator lengths against IK when a platform is given)."""
    return validate_plan(read_plan_document(path), str(path), platform=platform)


def read_plan_document(path: str | os.PathLike) -> Any:
    """The JSON document of a plan file, not yet checked (what :func:`plans.signing.verify_plan`
    looks at before the checks, so it can name what an edit changed)."""
    path = Path(path)
    text = read_text(path, "plan")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFileError(f"{path}: not a complete JSON document (truncated or corrupt?): {exc.msg} "
                            f"at line {exc.lineno}") from None
    except RecursionError:
        raise DataFileError(f"{path}: JSON nested too deeply to be a plan") from None


@functools.lru_cache(maxsize=1)
def _plan_validator():
    """PLAN_SCHEMA's validator (jsonschema.validate would re-check the schema at every call; the
    schema itself is checked against the metaschema by tests/test_file_schemas.py)."""
    return jsonschema.Draft202012Validator(PLAN_SCHEMA)


def validate_plan(plan: Any, where: str = "plan", platform: PlatformKinematics | None = None) -> dict:
    if not isinstance(plan, dict):
        raise DataFileError(f"{where}: expected a JSON object, got {type(plan).__name__}")
    if plan.get("schema") != PLAN_SCHEMA_NAME:
        raise DataFileError(f"{where}: field 'schema' = {plan.get('schema')!r}, expected {PLAN_SCHEMA_NAME!r}")
    version = plan.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        raise DataFileError(f"{where}: field 'version' = {version!r} is not an integer")
    if version > PLAN_VERSION:
        raise DataFileError(f"{where}: plan version {version} is newer than this anklerehab ({__version__}) "
                            f"supports (versions 1..{PLAN_VERSION}); upgrade anklerehab")
    bad = first_non_finite(plan)
    if bad is not None:
        raise DataFileError(f"{where}: field '{bad[0]}' = {bad[1]}: every number in a plan must be finite")
    exc = jsonschema.exceptions.best_match(_plan_validator().iter_errors(plan))  # what jsonschema.validate raises
    if exc is not None:
        field = "/".join(str(p) for p in exc.absolute_path) or "(top level)"
        raise DataFileError(f"{where}: field '{field}': {exc.message}") from None
    if plan["content_sha256"] != content_hash(plan):
        raise DataFileError(f"{where}: content hash mismatch: the plan was edited after it was exported "
                            f"(field 'content_sha256'); re-plan instead of editing")
    check_consistency(plan, where, platform=platform)
    return plan


def check_consistency(plan: Mapping, where: str = "plan", platform: PlatformKinematics | None = None) -> None:
    tr = plan["trajectory"]
    t = np.asarray(tr["time_s"], float)
    n = t.shape[0]
    period = float(plan["control_period_s"])
    for problem in (timing_problem(t, period), impedance_schedule_problem(plan["impedance_schedule"], t, period)):
        if problem is not None:
            raise DataFileError(f"{where}: field {problem}")
    arrays = {}
    for key in ("q_rad", "qdot_rad_s", "foot_euler_xyz_rad", "foot_euler_xyz_rate_rad_s",
                "platform_euler_xyz_rad", "actuator_lengths_m", "actuator_velocities_m_s"):
        try:
            a = np.asarray(tr[key], float)
        except ValueError:
            raise DataFileError(f"{where}: field 'trajectory/{key}' has rows of different lengths") from None
        if a.ndim != 2 or a.shape[0] != n:
            raise DataFileError(f"{where}: field 'trajectory/{key}' has {a.shape[0] if a.ndim else 0} rows, "
                                f"expected {n} (one per time sample)")
        if not np.all(np.isfinite(a)):
            raise DataFileError(f"{where}: field 'trajectory/{key}' contains non-finite values")
        arrays[key] = a
    n_act = len(plan["actuator_names"])
    for key in ("actuator_lengths_m", "actuator_velocities_m_s"):
        if arrays[key].shape[1] != n_act:
            raise DataFileError(f"{where}: field 'trajectory/{key}' has {arrays[key].shape[1]} columns, "
                                f"expected {n_act} (actuator_names)")
    dt = np.diff(t)
    q = arrays["q_rad"]
    lo = np.asarray(plan["limits"]["q_lower_rad"], float)
    hi = np.asarray(plan["limits"]["q_upper_rad"], float)
    for i, name in enumerate(plan["joint_names"]):
        bad = (q[:, i] < lo[i] - 1e-9) | (q[:, i] > hi[i] + 1e-9)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise DataFileError(f"{where}: field 'trajectory/q_rad' {name} = {np.degrees(q[k, i]):.3f} deg at "
                                f"t = {t[k]:g} s is outside the planned range [{np.degrees(lo[i]):.2f}, "
                                f"{np.degrees(hi[i]):.2f}] deg")
    # rates must be the derivatives of the positions (trapezoidal check, loose tolerance)
    for key, dkey in (("q_rad", "qdot_rad_s"), ("actuator_lengths_m", "actuator_velocities_m_s"),
                      ("foot_euler_xyz_rad", "foot_euler_xyz_rate_rad_s")):
        x, v = arrays[key], arrays[dkey]
        resid = np.diff(x, axis=0) - 0.5 * (v[1:] + v[:-1]) * dt[:, None]
        scale = np.max(np.abs(v)) * period + 1e-9
        if np.max(np.abs(resid)) > 0.05 * scale + 1e-9:
            raise DataFileError(f"{where}: field 'trajectory/{dkey}' is not the time derivative of "
                                f"'trajectory/{key}' (mismatch {np.max(np.abs(resid)):.3g})")
    rng = plan["limits"].get("actuator_length_range_m")
    L = arrays["actuator_lengths_m"]
    if rng is not None and (np.min(L) < rng[0] - 1e-9 or np.max(L) > rng[1] + 1e-9):
        raise DataFileError(f"{where}: field 'trajectory/actuator_lengths_m' spans [{np.min(L):.5f}, "
                            f"{np.max(L):.5f}] m, outside the stroke [{rng[0]:.5f}, {rng[1]:.5f}] m")
    if not np.allclose(arrays["platform_euler_xyz_rad"], arrays["foot_euler_xyz_rad"], atol=1e-12):
        raise DataFileError(f"{where}: field 'trajectory/platform_euler_xyz_rad' differs from the foot "
                            f"orientation, but the foot is strapped to the platform")
    if platform is not None:
        E = arrays["platform_euler_xyz_rad"]
        idx = np.unique(np.linspace(0, n - 1, min(n, 200)).astype(int))
        ik = np.stack([np.asarray(platform.lengths(E[k]), float).reshape(-1) for k in idx])
        err = np.max(np.abs(ik - L[idx]))
        if ik.shape[1] != L.shape[1] or err > IK_TOLERANCE_M:
            raise DataFileError(f"{where}: field 'trajectory/actuator_lengths_m' does not match the platform's "
                                f"inverse kinematics (max difference {err:.3g} m > {IK_TOLERANCE_M:g} m): "
                                f"planned for another platform?")


def timing_problem(t: ArrayLike, period: float, duration_max: float = PLAN_DURATION_MAX_S) -> str | None:
    """None when the sample times ``t`` are finite, start at 0, increase strictly every ``period``
    (the last interval may be shorter) and last at most ``duration_max``, and the period is inside
    CONTROL_PERIOD_RANGE_S; else what is wrong, starting with the field's name."""
    t = np.asarray(t, float)
    lo, hi = CONTROL_PERIOD_RANGE_S
    if not (math.isfinite(period) and lo <= period <= hi):
        return (f"'control_period_s' = {period:g} s is outside the allowed range [{lo:g}, {hi:g}] s "
                f"(the robot's inner force loop to a 100 Hz impedance loop)")
    if t.ndim != 1 or t.size < 2:
        return f"'trajectory/time_s' needs at least 2 samples, got {t.size}"
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        return f"'trajectory/time_s' sample {int(bad[0])} = {t[bad[0]]} is not finite"
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0)) + 1
        return f"'trajectory/time_s' must increase strictly; sample {k} (t = {t[k]:g} s) does not"
    if t[-1] - t[0] > duration_max:
        return (f"'trajectory/time_s' spans {t[-1] - t[0]:g} s, longer than the allowed "
                f"{duration_max:g} s (PLAN_DURATION_MAX_S)")
    tol = 1e-6 * period  # relative: a there-and-back cycle's times are sums of the intervals
    if t[0] != 0.0 or np.any(np.abs(dt[:-1] - period) > tol) or dt[-1] > period + tol:
        k = int(np.argmax(np.abs(dt - period) > tol)) + 1 if t[0] == 0.0 else 0
        return (f"'trajectory/time_s' must start at 0 and be sampled every control_period_s = {period:g} s "
                f"(sample {k}: t = {t[k]:.9g} s)")
    return None


def impedance_problem(K: ArrayLike, B: ArrayLike) -> str | None:
    """None when stiffness K (N m/rad) and damping B (N m s/rad), 3 x 3, are finite, symmetric,
    positive definite and their eigenvalues within STIFFNESS_MAX_NM_PER_RAD and
    DAMPING_MAX_NMS_PER_RAD; else what is wrong, starting with 'stiffness' or 'damping'."""
    for name, M, hi, unit in (("stiffness", K, STIFFNESS_MAX_NM_PER_RAD, "N m/rad"),
                              ("damping", B, DAMPING_MAX_NMS_PER_RAD, "N m s/rad")):
        M = np.asarray(M, float)
        if M.shape != (3, 3):
            return f"{name} must be a 3 x 3 matrix, got shape {M.shape}"
        if not np.all(np.isfinite(M)):
            return f"{name} {M.tolist()} is not finite"
        asym = np.abs(M - M.T)
        if np.max(asym) > SYMMETRY_RTOL * max(np.max(np.abs(M)), 1e-300):
            i, j = np.unravel_index(int(np.argmax(asym)), asym.shape)
            return (f"{name} is not symmetric: [{i}][{j}] = {M[i, j]:g} but [{j}][{i}] = {M[j, i]:g} {unit} "
                    f"(a non-symmetric impedance is not passive)")
        if np.max(np.abs(M)) > 1e3 * hi:   # far beyond any allowed eigenvalue (and M + M.T would overflow)
            return f"{name} entry {np.max(np.abs(M)):g} {unit} is far above the allowed (0, {hi:g}] {unit}"
        try:
            eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        except np.linalg.LinAlgError:
            return f"{name} {M.tolist()}: its eigenvalues cannot be computed; allowed (0, {hi:g}] {unit}"
        if eig[0] <= 0.0:
            return (f"{name} is not positive definite: eigenvalue {eig[0]:g} {unit}, allowed (0, {hi:g}] {unit} "
                    f"(diagonal {np.diag(M).tolist()})")
        if eig[-1] > hi:
            return f"{name} eigenvalue {eig[-1]:g} {unit} is above the allowed (0, {hi:g}] {unit}"
    return None


def impedance_schedule_problem(schedule: Sequence[Mapping], t: ArrayLike, period: float) -> str | None:
    """None when the impedance schedule's segments are contiguous, each longer than zero, cover
    the sample times ``t`` (the last one to within one period: the plan's duration is rounded up to
    whole periods) and each has an admissible impedance (:func:`impedance_problem`); else what is
    wrong, starting with the field's name."""
    t = np.asarray(t, float)
    prev_end = None
    for k, seg in enumerate(schedule):
        t0, t1 = float(seg["t_start_s"]), float(seg["t_end_s"])
        field = f"'impedance_schedule/{k}"
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
            return f"{field}': t_start_s = {t0:g} s, t_end_s = {t1:g} s: need finite times with t_end_s > t_start_s"
        if prev_end is None and t0 > t[0] + 1e-9:
            return f"{field}/t_start_s' = {t0:g} s: the schedule must start at the plan's start t = {t[0]:g} s"
        if prev_end is not None and abs(t0 - prev_end) > 1e-9 * max(1.0, abs(prev_end)):
            return (f"{field}/t_start_s' = {t0:.9g} s: segments must be contiguous (the previous one ends at "
                    f"{prev_end:.9g} s)")
        prev_end = t1
        problem = impedance_problem(seg["stiffness_Nm_per_rad"], seg["damping_Nms_per_rad"])
        if problem is not None:
            key = "stiffness_Nm_per_rad" if problem.startswith("stiffness") else "damping_Nms_per_rad"
            return f"{field}/{key}': {problem}"
    if prev_end is None or prev_end < t[-1] - period - 1e-9:
        return (f"'impedance_schedule' ends at t = {prev_end:g} s, before the plan's last sample "
                f"t = {t[-1]:g} s")
    return None


def rehash(plan: dict) -> dict:
    plan["content_sha256"] = content_hash(plan)
    return plan
