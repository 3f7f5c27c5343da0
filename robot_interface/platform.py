"""The 4-link U-P-S parallel platform of thesis Ch 3 (final design, Table 3.5).

The user's ankle is part of the kinematic chain: the shank is fixed to the base, the foot to the end
effector (EE), and the EE rotates about the centre of rotation A (modelled as a spherical joint).
Four actuated U-P-S links make the 3-DOF mechanism redundantly actuated.

Frames and signs (docs/design.md): robot base frame with origin O on the base plane, axes those of
the anatomical frame G (x medial, y anterior/toes, z from the base to the foot plate = inferior).
Orientation: XYZ intrinsic Euler angles ``theta = [x, y, z]``, ``R = Rx(x) Ry(y) Rz(z)``, +x
plantarflexion, +y inversion, +z abduction. Link vector (3.2): ``L_i = A + R (P_i - A) - B_i``.

Jacobians (both 4 x 3, m/rad):

* ``J``        : ``l_dot = J @ theta_dot`` (Euler-angle rates). ``tau = J.T @ F`` is the generalised
  torque conjugate to the Euler rates (the thesis's "moments along the Euler axes", Table A.1/3.6).
* ``J_omega``  : ``l_dot = J_omega @ omega`` (spatial angular velocity in the base frame); ``m =
  J_omega.T @ F`` is the Cartesian moment about A. ``J = J_omega @ E(theta)``, ``omega = E theta_dot``.

Every kinematic expression is written once in CasADi (SX) and evaluated through ``casadi.Function``;
the optimiser can call ``Platform.f_kinematics`` symbolically.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import casadi as ca
import numpy as np

from anklecore import compiled as _compiled
from anklecore.errors import DataFileError, ModelRangeError, SolverError
from anklecore.resources import data_path
from anklecore.schema import show, slash_path
from biomech.kinematics import rot_x, rot_z, rotation_xyz
from biomech.parameters import closest
from robot_interface.actuators import ActuatorData, default_actuator_data

DEFAULT_PLATFORM_FILE = data_path("platform.yaml")
ACTUATORS_FILE_NAME = "data/actuators.yaml"
SCHEMA = "anklerehab.platform"
SUPPORTED_VERSIONS = (1,)

# Thesis App A, Table A.1: (orientation deg, generalised moments Nm). "+-a, +-b, -+c" is listed as
# its two sign cases; every row is also applied with the opposite sign.
TABLE_A1_LOAD_CASES: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((0, 0, 0), (100, 40, -40)),
    ((0, 0, 0), (100, 0, 0)),
    ((0, 0, 0), (0, 40, 0)),
    ((0, 0, 0), (0, 0, 40)),
    ((40, 20, -30), (100, 40, -40)),
    ((-40, -20, 30), (100, 40, -40)),
    ((40, 0, 0), (100, 0, 0)),
    ((0, 20, 0), (0, 40, 0)),
    ((0, 0, 30), (0, 0, 40)),
    ((-40, 0, 0), (100, 0, 0)),
    ((0, -20, 0), (0, 40, 0)),
    ((0, 0, -30), (0, 0, 40)),
)


# --------------------------------------------------------------------------------------------
# Parameter objects
# --------------------------------------------------------------------------------------------

def _frozen(a) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class PlatformGeometry:
    """Attachment points and limits. Positions in the robot base frame (metres) at neutral.

    ``base_points`` B_i (U-joint centres), ``platform_points`` P_i (S-joint centres, fixed to the
    EE; at other poses ``A + R (P_i - A)``), ``centre`` A (= OA). Lengths/forces per link.
    """

    base_points: np.ndarray
    platform_points: np.ndarray
    centre: np.ndarray
    length_min: np.ndarray
    length_max: np.ndarray
    stroke: float = 0.1
    force_max: float = 2000.0
    speed_max: float = 0.066
    ujoint_max: float = math.radians(35.0)
    sjoint_ac_min: float = math.radians(50.0)
    sjoint_ac_max: float = math.pi
    sjoint_c_axis: np.ndarray = field(default_factory=lambda: _frozen([0.0, 0.0, -1.0]))
    condition_max: float = 50.0
    euler_y_max: float = math.radians(80.0)
    ujoint_phi: np.ndarray | None = None
    sources: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        for name in ("base_points", "platform_points", "centre", "length_min", "length_max", "sjoint_c_axis"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        n = self.base_points.shape[0]
        if self.ujoint_phi is None:
            object.__setattr__(self, "ujoint_phi", _frozen(self._perpendicular_phi()))
        else:
            object.__setattr__(self, "ujoint_phi", _frozen(self.ujoint_phi))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))
        _validate_geometry(self, where="PlatformGeometry")
        assert self.length_min.shape == (n,)

    @property
    def n_links(self) -> int:
        return int(self.base_points.shape[0])

    @property
    def platform_vectors(self) -> np.ndarray:
        """AP_i,0 = P_i - A (n x 3)."""
        return self.platform_points - self.centre

    def neutral_lengths(self) -> np.ndarray:
        return np.linalg.norm(self.platform_points - self.base_points, axis=1)

    def _perpendicular_phi(self) -> np.ndarray:
        # First U-joint axis perpendicular to the horizontal projection of the neutral link, so
        # that the neutral link is at alpha = beta = 0 only in its own vertical plane (assumed: Sec. 3.2 does not fix it).
        d = self.platform_points - self.base_points
        return np.arctan2(d[:, 1], d[:, 0]) + math.pi / 2

    def replace(self, **changes) -> "PlatformGeometry":
        return dataclasses.replace(self, **changes)


def _validate_geometry(g: PlatformGeometry, where: str) -> None:
    n = g.base_points.shape[0] if g.base_points.ndim == 2 else -1
    if g.base_points.ndim != 2 or g.base_points.shape[1] != 3 or n < 3:
        raise DataFileError(f"{where}: base_points must be an n x 3 array with n >= 3, got shape {g.base_points.shape}")
    if g.platform_points.shape != (n, 3):
        raise DataFileError(f"{where}: platform_points must have shape ({n}, 3) like base_points, got {g.platform_points.shape}")
    if g.centre.shape != (3,):
        raise DataFileError(f"{where}: centre must have 3 coordinates, got shape {g.centre.shape}")
    for name in ("base_points", "platform_points", "centre"):
        if not np.all(np.isfinite(getattr(g, name))):
            raise DataFileError(f"{where}: {name} must be finite")
    for name in ("length_min", "length_max"):
        arr = getattr(g, name)
        if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise DataFileError(f"{where}: {name} must be {n} positive lengths (m), got {arr.tolist()}")
    if np.any(g.length_max <= g.length_min):
        raise DataFileError(f"{where}: length_max {g.length_max.tolist()} must exceed length_min {g.length_min.tolist()}")
    l0 = np.linalg.norm(g.platform_points - g.base_points, axis=1)
    bad = np.flatnonzero((l0 < g.length_min - 1e-12) | (l0 > g.length_max + 1e-12))
    if bad.size:
        i = int(bad[0])
        raise DataFileError(
            f"{where}: the neutral length of link {i + 1} is {l0[i]:.4f} m, outside its length range "
            f"[{g.length_min[i]:.4f}, {g.length_max[i]:.4f}] m; the neutral pose must be reachable")
    for name, low, high in (("stroke", 0, None), ("force_max", 0, None), ("speed_max", 0, None),
                            ("ujoint_max", 0, math.pi / 2), ("condition_max", 1, None),
                            ("euler_y_max", 0, math.pi / 2)):
        v = getattr(g, name)
        if not math.isfinite(v) or v <= low or (high is not None and v > high):
            raise DataFileError(f"{where}: {name} = {v!r} must be in ({low}, {high if high is not None else 'inf'}]")
    if not (0 <= g.sjoint_ac_min < g.sjoint_ac_max <= math.pi + 1e-12):
        raise DataFileError(f"{where}: need 0 <= sjoint_ac_min < sjoint_ac_max <= 180 deg")
    if g.sjoint_c_axis.shape != (3,) or not np.isclose(np.linalg.norm(g.sjoint_c_axis), 1.0, atol=1e-6):
        raise DataFileError(f"{where}: sjoint_c_axis must be a unit 3-vector, got {g.sjoint_c_axis.tolist()}")
    if g.ujoint_phi.shape != (n,):
        raise DataFileError(f"{where}: ujoint_phi must have {n} angles")
    if np.any(np.linalg.norm(g.platform_points - g.centre, axis=1) < 1e-6):
        raise DataFileError(f"{where}: a platform point coincides with the centre of rotation")


def points_from_polar(r1: float, a1: float, a2: float, a3: float, theta0: float, theta1: float,
                      theta2: float, theta3: float, platform_plane_z: float, n_links: int = 4):
    """Table 3.2/3.5 parameters -> (B, P) with our reconstruction (assumed: Fig 3.2, which defines them, is missing; docs/design.md).

    Each angle t gives a mirror pair (t, 180 deg - t) across the y-z plane, collapsing to one point
    at t = +-90 deg. Base radii r1 (t0) and a1 r1 (t1), platform radii a2 r1 (t2), a3 r1 (t3).
    4 links: 1, 2 = t0/t2 pair (+x, -x), 3, 4 = t1/t3 pair. 3 links: 1 = t0/t2 (single),
    2, 3 = t1/t3 pair. Angles in radians.
    """
    def pair(r, t):
        return [(r * math.cos(t), r * math.sin(t)), (-r * math.cos(t), r * math.sin(t))]

    if n_links == 4:
        base = pair(r1, theta0) + pair(a1 * r1, theta1)
        plat = pair(a2 * r1, theta2) + pair(a3 * r1, theta3)
    elif n_links == 3:
        base = [(r1 * math.cos(theta0), r1 * math.sin(theta0))] + pair(a1 * r1, theta1)
        plat = [(a2 * r1 * math.cos(theta2), a2 * r1 * math.sin(theta2))] + pair(a3 * r1, theta3)
    else:
        raise DataFileError(f"geometry.n_links = {n_links}: the polar layout supports 3 or 4 links")
    B = np.array([[x, y, 0.0] for x, y in base])
    P = np.array([[x, y, platform_plane_z] for x, y in plat])
    return B, P


@dataclass(frozen=True)
class DynamicsParams:
    """Ch 8 rigid-body parameters (placeholders, see data/platform.yaml). SI, platform frame."""

    gravity: np.ndarray
    ee_mass: float
    ee_com_from_centre: np.ndarray
    ee_inertia_com: np.ndarray
    link_distal_mass: float
    link_distal_com_offset: float
    sources: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        for name in ("gravity", "ee_com_from_centre", "ee_inertia_com"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))


@dataclass(frozen=True)
class AnalysisSettings:
    centre_variation_half_width: float = 0.015
    centre_variation_points: int = 3
    grid_step_xy: float = math.radians(1.0)
    grid_step_z: float = math.radians(2.0)
    grid_extent: tuple[float, float, float] = (math.radians(75), math.radians(60), math.radians(120))
    passive_joint_limits: bool = True


@dataclass(frozen=True)
class PlatformData:
    """Everything data/platform.yaml holds, and the actuators' Table C.1 values (``actuators``,
    read from data/actuators.yaml, their one source)."""

    geometry: PlatformGeometry
    actuators: ActuatorData
    dynamics: DynamicsParams | None
    analysis: AnalysisSettings
    path: str
    version: int


# --------------------------------------------------------------------------------------------
# Loader / validator
# --------------------------------------------------------------------------------------------

_ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}


@dataclass(frozen=True)
class Entry:
    """One value of a platform data file, ``{value, unit, source}``: its shape (``()`` a number,
    ``(3,)`` / ``(3, 3)`` fixed lists, ``"points"`` an n x 3 list with n >= 3), inclusive bounds in
    SI units or radians, whether it is an angle (unit ``deg`` or ``rad``), an integer, a flag
    (true/false) or a text, and whether the file must have it. PLATFORM_ENTRIES is the table of
    them; the file's JSON schema is generated from it (:func:`platform_file_schema`)."""

    shape: tuple[int, ...] | str = ()
    low: float | None = None
    high: float | None = None
    angle: bool = False
    integer: bool = False
    flag: bool = False
    text: bool = False
    required: bool = True


_ANGLE_EPS = 1e-12   # 180 deg (pi) and 90 deg must pass after the deg -> rad conversion
_POSITIVE = Entry(low=1e-6)
POLAR_KEYS = ("n_links", "r1", "a1", "a2", "a3", "platform_plane_z", "theta0", "theta1", "theta2", "theta3")
POINTS_KEYS = ("base_points_m", "platform_points_m")
LAYOUTS = ("polar", "points")
PLATFORM_ENTRIES: Mapping[str, Mapping[str, Entry]] = MappingProxyType({
    "geometry": MappingProxyType({
        "centre_m": Entry((3,)),
        "n_links": Entry(integer=True, low=3, high=4, required=False),
        **{k: dataclasses.replace(_POSITIVE, required=False) for k in ("r1", "a1", "a2", "a3", "platform_plane_z")},
        **{k: Entry(angle=True, low=-2 * math.pi, high=2 * math.pi, required=False)
           for k in ("theta0", "theta1", "theta2", "theta3")},
        "delta": Entry(required=False),   # its meaning is lost with Fig 3.2 (data/platform.yaml)
        "base_points_m": Entry("points", required=False),
        "platform_points_m": Entry("points", required=False),
    }),
    "limits": MappingProxyType({
        "stroke": Entry(low=1e-9), "force_max": Entry(low=1e-9), "speed_max": Entry(low=1e-9),
        "length_min": _POSITIVE, "length_max": _POSITIVE,
        "ujoint_max": Entry(angle=True, low=0.0, high=math.pi / 2 + _ANGLE_EPS),
        "sjoint_ac_min": Entry(angle=True, low=0.0, high=math.pi + _ANGLE_EPS),
        "sjoint_ac_max": Entry(angle=True, low=0.0, high=math.pi + _ANGLE_EPS),
        "euler_y_max": Entry(angle=True, low=0.0, high=math.pi / 2 + _ANGLE_EPS),
        "sjoint_c_axis": Entry((3,)),
        "condition_max": Entry(low=1.0),
    }),
    "analysis": MappingProxyType({
        "centre_variation_half_width": Entry(low=0.0, high=0.1),
        "centre_variation_points": Entry(integer=True, low=1, high=9),
        "grid_step_xy": Entry(angle=True, low=1e-4, high=0.2),
        "grid_step_z": Entry(angle=True, low=1e-4, high=0.2),
        "grid_extent": Entry((3,), angle=True, low=0.01, high=math.pi),
        "passive_joint_limits": Entry(flag=True),
        "ujoint_phi_rule": Entry(text=True, required=False),
    }),
    "dynamics": MappingProxyType({
        "gravity": Entry((3,)), "ee_mass": Entry(low=0.0), "ee_com_from_centre": Entry((3,)),
        "ee_inertia_com": Entry((3, 3)), "link_distal_mass": Entry(low=0.0), "link_distal_com_offset": Entry(low=0.0),
    }),
})
OPTIONAL_SECTIONS = ("dynamics",)
_TOP_KEYS = ("schema", "version", "description", *PLATFORM_ENTRIES)


def _value_schema(e: Entry, scale: float = 1.0) -> dict:
    """The schema of an entry's ``value``; ``scale``: SI (rad) per file unit, for an angle's bounds."""
    if e.flag:
        return {"type": "boolean"}
    if e.text:
        return {"type": "string"}
    num: dict[str, Any] = {"type": "integer" if e.integer else "number"}
    if e.low is not None:
        num["minimum"] = e.low / scale
    if e.high is not None:
        num["maximum"] = e.high / scale
    if e.shape == "points":
        return {"type": "array", "minItems": 3, "items": {"type": "array", "items": num, "minItems": 3, "maxItems": 3}}
    for n in reversed(e.shape):
        num = {"type": "array", "items": num, "minItems": n, "maxItems": n}
    return num


def _entry_schema(e: Entry) -> dict:
    out: dict[str, Any] = {"type": "object", "required": ["value", "source"],
                           "properties": {"source": {"type": "string", "pattern": r"\S"}}}
    if e.angle:
        out["required"].append("unit")
        out["properties"]["unit"] = {"enum": list(_ANGLE_UNITS)}
        out["allOf"] = [{"if": {"properties": {"unit": {"const": u}}},
                         "then": {"properties": {"value": _value_schema(e, scale)}}} for u, scale in _ANGLE_UNITS.items()]
    else:
        out["properties"]["value"] = _value_schema(e)
    return out


@functools.lru_cache(maxsize=1)
def platform_file_schema() -> dict:
    """The JSON schema of a platform data file, generated from PLATFORM_ENTRIES."""
    sections = {}
    for name, entries in PLATFORM_ENTRIES.items():
        sections[name] = {"type": "object", "additionalProperties": False,
                          "required": [k for k, e in entries.items() if e.required],
                          "properties": {k: _entry_schema(e) for k, e in entries.items()}}
    geo = sections["geometry"]
    geo["properties"]["layout"] = {"enum": list(LAYOUTS)}
    geo["required"].insert(0, "layout")
    geo["allOf"] = [{"if": {"required": ["layout"], "properties": {"layout": {"const": layout}}},
                     "then": {"required": list(keys)}}
                    for layout, keys in (("polar", POLAR_KEYS), ("points", POINTS_KEYS))]
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "anklerehab platform data file",
            "type": "object", "additionalProperties": False,
            "required": ["schema", "version", *(k for k in PLATFORM_ENTRIES if k not in OPTIONAL_SECTIONS)],
            "properties": {"schema": {"const": SCHEMA}, "version": {"enum": list(SUPPORTED_VERSIONS)},
                           "description": {"type": "string"}, **sections}}


def _numbers_from_text(doc):
    """A copy of the document with numeric text in entry values read as numbers: PyYAML (YAML 1.1)
    reads ``1.0e6`` as a string."""
    def num(v):
        if isinstance(v, str):
            try:
                return float(v)
            except ValueError:
                return v
        return [num(x) for x in v] if isinstance(v, list) else v

    if not isinstance(doc, Mapping):
        return doc
    out = dict(doc)
    for name, entries in PLATFORM_ENTRIES.items():
        sec = doc.get(name)
        if not isinstance(sec, Mapping):
            continue
        out[name] = {k: ({**node, "value": num(node["value"])}
                         if isinstance(node, Mapping) and "value" in node and not entries.get(k, Entry()).text else node)
                     for k, node in sec.items()}
    return out


def _at(doc, path):
    for k in path:
        doc = doc[k]
    return doc


def _platform_message(doc, problem) -> str:
    """A schema problem of a platform file in the words of its messages (section.key, value, range)."""
    p = problem.path
    if problem.keyword == "additionalProperties" and isinstance(problem.value, Mapping):
        extra = str(next(k for k in problem.value if k not in problem.schema.get("properties", {})))
        if not p and extra == "actuators":
            return (f"actuators: the actuator parameters (Table C.1) are read from {ACTUATORS_FILE_NAME} only; "
                    "remove this section")
        if not p:
            return f"{extra}: unknown section{closest(extra, _TOP_KEYS)}; allowed: {', '.join(_TOP_KEYS)}"
        entries = [*PLATFORM_ENTRIES[str(p[0])], *(["layout"] if p[0] == "geometry" else [])]
        return f"{p[0]}.{extra}: unknown entry{closest(extra, entries)}; allowed: {', '.join(entries)}"
    if problem.keyword == "finite" and (not p or str(p[0]) not in PLATFORM_ENTRIES or len(p) < 2
                                        or str(p[1]) not in PLATFORM_ENTRIES[str(p[0])]):
        return f"field '{slash_path(p)}' {problem.text}"
    if problem.keyword == "required" and len(p) < 2:
        missing = next(k for k in problem.expected if not (isinstance(problem.value, Mapping) and k in problem.value))
        if p == ("geometry",) and missing == "layout":
            return f"geometry.layout = None: allowed {' or '.join(map(repr, LAYOUTS))}"
        if p:
            return f"{p[0]}.{missing}: missing"
        if missing not in ("schema", "version"):
            return f"section '{missing}' is missing or not a mapping"
        p = (missing,)
    if p and p[0] == "schema":
        return f"schema must be {SCHEMA!r}, got {doc.get('schema')!r}"
    if p and p[0] == "version":
        return f"version {doc.get('version')!r} is not supported (supported: {list(SUPPORTED_VERSIONS)})"
    if len(p) == 1:
        return f"section '{p[0]}' is missing or not a mapping"
    section, key = str(p[0]), str(p[1])
    where = f"{section}.{key}"
    if section == "geometry" and key == "layout":
        return f"geometry.layout = {show(doc['geometry'].get('layout'))}: allowed {' or '.join(map(repr, LAYOUTS))}"
    entry, node, rest = PLATFORM_ENTRIES[section][key], _at(doc, p[:2]), p[2:]
    if not isinstance(node, Mapping) or not rest and (problem.keyword == "type" or "value" not in node):
        return f"{where}: expected a mapping with 'value', 'unit' and 'source', got {show(node)}"
    if rest and (rest[0] not in ("value", "source", "unit") or rest[0] == "unit" and not entry.angle):
        return f"field '{slash_path(p)}' {problem.text}"   # a key the loader does not read
    if not rest and "source" not in node or rest and rest[0] == "source":
        return f"{where}: every value needs a non-empty 'source' (thesis table, reconstruction or assumed)"
    if not rest and "unit" not in node or rest and rest[0] == "unit":
        return f"{where}: angle unit must be 'deg' or 'rad', got {show(node.get('unit'))}"
    value = node["value"]
    if entry.flag:
        return f"{where}: expected true or false, got {show(value)}"
    if entry.text:
        return f"{where}: expected a text, got {show(value)}"
    if problem.keyword == "finite":
        return f"{where}: value {show(value)} must be finite"
    if problem.keyword in ("type", "minItems", "maxItems"):
        bad = _at(value, rest[1:])
        if isinstance(bad, list) or len(rest) > 1 and problem.keyword != "type" or entry.shape and not isinstance(value, list):
            shape = "an n x 3 list with n >= 3" if entry.shape == "points" else f"shape {entry.shape}"
            return f"{where}: expected {shape}, got {show(value)}"
        if entry.integer and isinstance(bad, (int, float)) and not isinstance(bad, bool):
            return f"{where}: expected an integer, got {show(value)}"
        return f"{where}: value {show(value)} is not numeric"
    unit, scale = (node.get("unit"), _ANGLE_UNITS.get(node.get("unit"), 1.0)) if entry.angle else ("", 1.0)
    lo = "-inf" if entry.low is None else f"{entry.low / scale:g}"
    hi = "inf" if entry.high is None else f"{entry.high / scale:g}"
    return f"{where} = {show(value)} is outside the allowed range [{lo}, {hi}]{' ' + unit if unit else ''}"


def load_platform(path: str | os.PathLike | None = None) -> PlatformData:
    """Read and validate a platform data file (default: data/platform.yaml): its JSON schema
    (generated from PLATFORM_ENTRIES, through anklecore.schema), then what a schema cannot say
    (the neutral pose reachable, the length range within the stroke, the inertia positive).

    Raises ``DataFileError`` naming the file, the field, the value and the allowed range.
    """
    from anklecore import schema
    from anklecore.io import read_yaml

    p = Path(path) if path is not None else DEFAULT_PLATFORM_FILE
    doc = read_yaml(p, "platform data file")
    if not isinstance(doc, Mapping):
        raise DataFileError(f"{p}: expected a YAML mapping at the top level")
    doc = _numbers_from_text(doc)
    try:
        schema.check(doc, platform_file_schema(), str(p), message=lambda problem: f"{p}: {_platform_message(doc, problem)}")
        return _parse(doc, p)
    except DataFileError as exc:
        msg = str(exc)
        raise DataFileError(msg if msg.startswith(str(p)) else f"{p}: {msg}") from None


def _value(section: Mapping, key: str, entry: Entry):
    """(value in SI units / radians, source) of a checked entry; (None, None) if it is absent."""
    node = section.get(key)
    if node is None:
        return None, None
    value, source = node["value"], node["source"]
    if entry.flag or entry.text:
        return value, source
    if entry.integer:
        return int(value), source
    arr = np.asarray(value, dtype=float) * (_ANGLE_UNITS[node["unit"]] if entry.angle else 1.0)
    return (float(arr) if arr.ndim == 0 else arr), source


def _section_values(doc: Mapping, name: str, sources: dict | None = None) -> dict:
    entries = PLATFORM_ENTRIES[name]
    out = {}
    for key, entry in entries.items():
        value, src = _value(doc.get(name) or {}, key, entry)
        if value is not None:
            out[key] = value
            if sources is not None:
                sources[key] = src
    return out


def _parse(doc: Mapping, p: Path) -> PlatformData:
    sources: dict[str, str] = {}
    geo_src: dict[str, str] = {}
    geo = _section_values(doc, "geometry", geo_src)
    layout = doc["geometry"]["layout"]
    centre, sources["centre"] = geo["centre_m"], geo_src["centre_m"]
    if layout == "polar":
        vals = {k: geo[k] for k in POLAR_KEYS if k != "n_links"}
        sources.update({k: geo_src[k] for k in POLAR_KEYS})
        if "delta" in geo_src:
            sources["delta"] = geo_src["delta"]
        B, P = points_from_polar(n_links=geo["n_links"], **vals)
        sources["base_points"] = sources["platform_points"] = "reconstruction, spec ch3 §3.1 from " + sources["r1"]
    else:
        B, P = np.asarray(geo["base_points_m"]), np.asarray(geo["platform_points_m"])
        sources["base_points"], sources["platform_points"] = geo_src["base_points_m"], geo_src["platform_points_m"]
        if P.shape != B.shape:
            raise DataFileError(f"geometry.platform_points_m: expected shape {B.shape} like base_points_m, got {P.shape}")
    n = B.shape[0]

    lim_src: dict[str, str] = {}
    lim = _section_values(doc, "limits", lim_src)
    sources.update(lim_src)
    lmin, lmax = np.full(n, lim.pop("length_min")), np.full(n, lim.pop("length_max"))
    if np.any(lmax - lmin > lim["stroke"] + 1e-9):
        raise DataFileError(f"limits: length_max - length_min = {np.max(lmax - lmin):.4f} m exceeds the stroke {lim['stroke']:.4f} m")
    try:
        geometry = PlatformGeometry(base_points=B, platform_points=P, centre=centre, length_min=lmin,
                                    length_max=lmax, sources=sources, **lim)
    except DataFileError as exc:
        raise DataFileError(str(exc).replace("PlatformGeometry", "geometry/limits")) from None

    an = _section_values(doc, "analysis")
    analysis = AnalysisSettings(an["centre_variation_half_width"], an["centre_variation_points"], an["grid_step_xy"],
                                an["grid_step_z"], tuple(float(e) for e in an["grid_extent"]), an["passive_joint_limits"])
    actuators = default_actuator_data()

    dynamics = None
    if doc.get("dynamics") is not None:
        dsrc: dict[str, str] = {}
        dkw = _section_values(doc, "dynamics", dsrc)
        I = dkw["ee_inertia_com"]
        if not np.allclose(I, I.T) or np.min(np.linalg.eigvalsh(I)) < 0:
            raise DataFileError(f"dynamics.ee_inertia_com: must be symmetric positive semi-definite, got {I.tolist()}")
        dynamics = DynamicsParams(sources=dsrc, **dkw)
    return PlatformData(geometry, actuators, dynamics, analysis, str(p), int(doc["version"]))


# --------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PoseReport:
    """Kinematics at one pose (SI, radians)."""

    theta: np.ndarray
    lengths: np.ndarray
    jacobian: np.ndarray          # l_dot = J theta_dot (Euler rates), n x 3
    jacobian_omega: np.ndarray    # l_dot = J_omega omega (spatial angular velocity), n x 3
    unit_vectors: np.ndarray      # L_hat_i (n x 3), from B_i towards P_i
    condition: float
    ujoint_angles: np.ndarray     # (n, 2): alpha, beta
    sjoint_ac_angle: np.ndarray   # (n,)


class Platform:
    """Kinematics of a U-P-S platform rotating about its centre (CasADi expressions): the one
    platform type. It is also what a plan needs of a platform (``plans.format.PlatformKinematics``:
    ``names``, ``n_links``, ``length_range``, ``speed_max``, ``source``, ``lengths``, ``jacobian``).
    ``data`` is the data file's content when the platform was loaded from one."""

    def __init__(self, geometry: PlatformGeometry, data: "PlatformData | None" = None, source: str = ""):
        self.geometry = geometry
        self.data = data
        self.source = source or (f"robot_interface.platform ({Path(data.path).name} v{data.version})" if data
                                 else "robot_interface.platform (geometry given in code)")
        self._build()

    @property
    def n_links(self) -> int:
        return self.geometry.n_links

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"actuator_{i + 1}" for i in range(self.n_links))

    @property
    def length_range(self) -> tuple[float, float]:
        """(m) the stroke every actuator can reach: the largest minimum and smallest maximum length."""
        return float(np.max(self.geometry.length_min)), float(np.min(self.geometry.length_max))

    @property
    def speed_max(self) -> float:
        return float(self.geometry.speed_max)

    # ---- symbolic model -------------------------------------------------------------------
    def _build(self) -> None:
        g = self.geometry
        n = g.n_links
        theta = ca.SX.sym("theta", 3)
        centre = ca.SX.sym("centre", 3)
        self.theta_sym, self.centre_sym = theta, centre
        R = rotation_xyz(theta)
        B = ca.DM(g.base_points.T)            # 3 x n
        P = ca.DM(g.platform_points.T)
        AP = P - ca.repmat(centre, 1, n)      # P_i fixed in the base frame at neutral (Sec. 3.3.3)
        RAP = ca.mtimes(R, AP)
        L = ca.repmat(centre, 1, n) + RAP - B
        l = ca.sqrt(ca.sum1(L * L)).T          # n x 1
        Lhat = L / ca.repmat(l.T, 3, 1)
        J = ca.jacobian(l, theta)              # (3.7): exact derivative of (3.3)
        J_omega = ca.vertcat(*[ca.cross(RAP[:, i], Lhat[:, i]).T for i in range(n)])
        # U-joint angles (8.7)/(8.21): v = Rz(phi)^T L_hat = [sin b, -sin a cos b, cos a cos b].
        # The U-joint is mounted tilted so that the neutral link lies along its axis (assumed: the
        # thesis's +-32 deg over the workspace is only possible with the +-35 deg joint centred).
        alpha, beta = [], []
        for i in range(n):
            v = ca.mtimes(ca.DM(self.ujoint_mount(i)).T, Lhat[:, i])
            beta.append(ca.asin(v[0]))
            alpha.append(ca.atan2(-v[1], v[2]))
        c_axis = ca.mtimes(R, ca.DM(g.sjoint_c_axis))
        ac = ca.vertcat(*[ca.acos(ca.fmin(1, ca.fmax(-1, ca.dot(Lhat[:, i], c_axis)))) for i in range(n)])
        uj = ca.horzcat(ca.vertcat(*alpha), ca.vertcat(*beta))
        self.f_lengths = ca.Function("platform_lengths", [theta, centre], [l], ["theta", "centre"], ["l"])
        self.f_kinematics = ca.Function(
            "platform_kinematics", [theta, centre], [l, J, J_omega, Lhat.T, uj, ac],
            ["theta", "centre"], ["l", "J", "J_omega", "L_hat", "ujoint", "sjoint_ac"])
        self.f_ik_jacobian = ca.Function("platform_ik_jacobian", [theta, centre], [l, J],
                                         ["theta", "centre"], ["l", "J"])
        # A general end-effector pose: the rotation theta about the centre AND a translation. The
        # centre alone cannot carry a translation: at theta = 0 the points sit at P whatever the centre.
        translation = ca.SX.sym("translation", 3)
        r_pose = ca.repmat(translation, 1, n) + RAP            # P_i' - centre
        L_pose = ca.repmat(centre, 1, n) + r_pose - B
        l_pose = ca.sqrt(ca.sum1(L_pose * L_pose)).T
        self.f_pose_links = ca.Function(
            "platform_pose_links", [theta, centre, translation],
            [l_pose, (L_pose / ca.repmat(l_pose.T, 3, 1)).T, r_pose.T],
            ["theta", "centre", "translation"], ["l", "L_hat", "r_from_centre"])
        self._L_sym = L

    def ujoint_mount(self, i: int) -> np.ndarray:
        """Mount frame Rz(phi_i) Rx(alpha0_i) of U-joint i; its z axis is the neutral link direction."""
        g = self.geometry
        Rz = rot_z(float(g.ujoint_phi[i]))
        d = g.platform_points[i] - g.base_points[i]
        v = Rz.T @ (d / np.linalg.norm(d))
        return Rz @ rot_x(math.atan2(-v[1], v[2]))

    # ---- numeric wrappers -------------------------------------------------------------------
    def _centre(self, centre) -> np.ndarray:
        return self.geometry.centre if centre is None else np.asarray(centre, dtype=float).reshape(3)

    def lengths(self, theta, centre=None) -> np.ndarray:
        """Actuator lengths l_i (m) at XYZ Euler angles theta (rad); no limit checks."""
        return np.asarray(self.f_lengths(_vec3(theta, "theta"), self._centre(centre))).ravel()

    def jacobian(self, theta, wrt: str = "euler", centre=None) -> np.ndarray:
        """n x 3 Jacobian: ``wrt='euler'`` l_dot = J theta_dot; ``wrt='omega'`` l_dot = J_omega omega."""
        out = self.f_kinematics(_vec3(theta, "theta"), self._centre(centre))
        if wrt == "euler":
            return np.asarray(out[1])
        if wrt == "omega":
            return np.asarray(out[2])
        raise ValueError(f"wrt must be 'euler' or 'omega', got {wrt!r}")

    def pose(self, theta, centre=None) -> PoseReport:
        th = _vec3(theta, "theta")
        l, J, Jw, Lh, uj, ac = (np.asarray(v) for v in self.f_kinematics(th, self._centre(centre)))
        return PoseReport(th, l.ravel(), J, Jw, Lh, condition_number(J), uj, ac.ravel())

    def inverse_kinematics(self, theta, centre=None, check: bool = True, passive: bool = False) -> np.ndarray:
        """Actuator lengths at theta; with ``check`` raise ModelRangeError outside the workspace
        (stroke limits), at a singular / low-manipulability pose, or (``passive``) past a passive
        joint limit."""
        if check:
            return self.check_pose(theta, centre=centre, passive=passive).lengths
        return self.lengths(theta, centre)

    def check_pose(self, theta, centre=None, passive: bool = False) -> PoseReport:
        """PoseReport if theta is a usable pose; ModelRangeError naming the violated limit otherwise."""
        g = self.geometry
        th = _vec3(theta, "theta")
        if abs(th[1]) > g.euler_y_max:
            raise ModelRangeError(
                f"theta y = {math.degrees(th[1]):.2f} deg is outside the allowed range "
                f"[-{math.degrees(g.euler_y_max):.1f}, {math.degrees(g.euler_y_max):.1f}] deg (XYZ Euler gimbal lock at 90 deg)")
        rep = self.pose(th, centre)
        for i, li in enumerate(rep.lengths):
            if li < g.length_min[i] or li > g.length_max[i]:
                raise ModelRangeError(
                    f"pose ({_deg3(th)}) deg is outside the workspace: actuator {i + 1} length {li:.4f} m is past "
                    f"its stroke limits [{g.length_min[i]:.4f}, {g.length_max[i]:.4f}] m")
        if not rep.condition <= g.condition_max:
            raise ModelRangeError(
                f"pose ({_deg3(th)}) deg is singular or near-singular: condition number of J = {rep.condition:.4g} "
                f"exceeds the allowed maximum {g.condition_max:g}")
        if passive:
            a = np.abs(rep.ujoint_angles)
            if np.any(a > g.ujoint_max):
                i, j = np.unravel_index(np.argmax(a), a.shape)
                raise ModelRangeError(
                    f"pose ({_deg3(th)}) deg: universal joint {i + 1} angle {'alpha' if j == 0 else 'beta'} = "
                    f"{math.degrees(rep.ujoint_angles[i, j]):.1f} deg is outside [-{math.degrees(g.ujoint_max):.0f}, "
                    f"{math.degrees(g.ujoint_max):.0f}] deg")
            bad = np.flatnonzero((rep.sjoint_ac_angle < g.sjoint_ac_min) | (rep.sjoint_ac_angle > g.sjoint_ac_max))
            if bad.size:
                i = int(bad[0])
                raise ModelRangeError(
                    f"pose ({_deg3(th)}) deg: spherical-joint complex {i + 1} angle(a, c) = "
                    f"{math.degrees(rep.sjoint_ac_angle[i]):.1f} deg is outside [{math.degrees(g.sjoint_ac_min):.0f}, "
                    f"{math.degrees(g.sjoint_ac_max):.0f}] deg")
        return rep

    # ---- forward kinematics ---------------------------------------------------------------
    def forward_kinematics(self, lengths, theta0=None, centre=None, *, tol: float = 1e-11,
                           residual_tol: float = 1e-6, max_iter: int = 50,
                           max_step: float = 0.3) -> np.ndarray:
        """Euler angles (rad) from measured actuator lengths (m), Levenberg-Marquardt on (8.54).

        ``residual_tol`` (m): largest accepted RMS length residual. Raises ModelRangeError if a
        length is past its stroke limits and SolverError if the iteration does not converge to a
        pose that reproduces the lengths (no solution near ``theta0``, inconsistent lengths, or
        the Euler representation's gimbal lock)."""
        g = self.geometry
        lm = np.asarray(lengths, dtype=float).ravel()
        if lm.shape != (g.n_links,) or not np.all(np.isfinite(lm)):
            raise ModelRangeError(f"lengths: expected {g.n_links} finite values (m), got {np.asarray(lengths).tolist()}")
        for i, li in enumerate(lm):
            if li < g.length_min[i] - 1e-9 or li > g.length_max[i] + 1e-9:
                raise ModelRangeError(f"lengths[{i}] = {li:.4f} m is past actuator {i + 1}'s stroke limits "
                                      f"[{g.length_min[i]:.4f}, {g.length_max[i]:.4f}] m")
        th = np.zeros(3) if theta0 is None else _vec3(theta0, "theta0")
        c = self._centre(centre)
        mu = 1e-3
        l, J = (np.asarray(v) for v in self.f_ik_jacobian(th, c))
        r = l.ravel() - lm
        cost = 0.5 * r @ r
        for it in range(max_iter):
            JTJ, g_ = J.T @ J, J.T @ r
            step = np.linalg.solve(JTJ + mu * np.diag(np.diag(JTJ) + 1e-12), -g_)
            step *= min(1.0, max_step / max(np.linalg.norm(step), 1e-300))   # trust region
            th_new = th + step
            if abs(th_new[1]) > g.euler_y_max or np.any(np.abs(th_new) > math.pi):
                raise SolverError(
                    f"forward kinematics diverged from theta0 = ({_deg3(np.zeros(3) if theta0 is None else theta0)}) deg "
                    f"to ({_deg3(th_new)}) deg, outside the Euler-angle domain (|x|, |z| <= 180 deg, "
                    f"|y| <= {math.degrees(g.euler_y_max):.0f} deg); the lengths {lm.round(5).tolist()} m may be unreachable")
            l_new, J_new = (np.asarray(v) for v in self.f_ik_jacobian(th_new, c))
            r_new = l_new.ravel() - lm
            cost_new = 0.5 * r_new @ r_new
            if cost_new <= cost:
                stalled = cost - cost_new <= 1e-12 * cost
                th, J, r, cost = th_new, J_new, r_new, cost_new
                mu = max(mu / 10, 1e-12)
                if np.max(np.abs(step)) < tol or cost < 1e-30 or stalled:
                    break
            else:
                mu *= 10
                if mu > 1e8:
                    break
        else:
            raise SolverError(f"forward kinematics did not converge in {max_iter} iterations from theta0 = "
                              f"({_deg3(np.zeros(3) if theta0 is None else theta0)}) deg; RMS length residual "
                              f"{math.sqrt(2 * cost / g.n_links):.3g} m")
        rms = math.sqrt(2 * cost / g.n_links)
        if not rms <= residual_tol:
            raise SolverError(
                f"forward kinematics from theta0 = ({_deg3(np.zeros(3) if theta0 is None else theta0)}) deg "
                f"stopped at ({_deg3(th)}) deg with RMS length residual {rms:.3g} m > {residual_tol:.3g} m: "
                f"the lengths {lm.round(5).tolist()} m are not reachable by a rotation about the centre")
        if abs(th[1]) > g.euler_y_max or condition_number(J) > g.condition_max:
            raise SolverError(f"forward kinematics converged to ({_deg3(th)}) deg, a singular pose or one past "
                              f"|y| = {math.degrees(g.euler_y_max):.0f} deg; start closer to the expected pose")
        return th

    def fk_function(self, n_iter: int = 3, name: str = "platform_fk_gn") -> ca.Function:
        """CasADi Function (l_meas, theta0, centre) -> (theta, residual_rms) doing ``n_iter``
        Gauss-Newton steps (8.55), unrolled: one call per control step, code-generatable.
        Warm-start from the previous sample; check ``residual_rms``."""
        n = self.geometry.n_links
        lm = ca.SX.sym("l_meas", n)
        th0 = ca.SX.sym("theta0", 3)
        c = ca.SX.sym("centre", 3)
        th = th0
        for _ in range(n_iter):
            l, J = self.f_ik_jacobian(th, c)
            th = th + ca.solve(ca.mtimes(J.T, J), ca.mtimes(J.T, lm - l))
        l = self.f_lengths(th, c)
        rms = ca.sqrt(ca.sumsqr(l - lm) / n)
        return ca.Function(name, [lm, th0, c], [th, rms], ["l_meas", "theta0", "centre"], ["theta", "residual_rms"])

    def control_function(self, n_iter: int = 2, name: str = "platform_control_step") -> ca.Function:
        """One control step's kinematics in a single Function: (l_meas, theta_prev, centre) ->
        (theta, residual_rms, J, J_pinv_T (n x 3), v0 (unit null vector of J^T, sum > 0), v_z
        (z components of the link unit vectors))."""
        n = self.geometry.n_links
        fk = self.fk_function(n_iter)
        lm, th0, c = ca.SX.sym("l_meas", n), ca.SX.sym("theta_prev", 3), ca.SX.sym("centre", 3)
        th, rms = fk(lm, th0, c)
        out = self.f_kinematics(th, c)
        J, Lhat = out[1], out[3]
        JpT = ca.mtimes(J, ca.inv(ca.mtimes(J.T, J)))           # (J^+)^T = J (J^T J)^-1
        # Null vector of J^T (n = 4): cofactor construction, no SVD needed symbolically.
        if n == 4:
            cols = [J[[k for k in range(4) if k != i], :] for i in range(4)]
            v = ca.vertcat(*[(-1) ** i * ca.det(cols[i]) for i in range(4)])
            v = v / ca.norm_2(v)
            v = v * ca.sign(ca.sum1(v) + 1e-300)
        else:
            v = ca.DM.zeros(n, 1)
        return ca.Function(name, [lm, th0, c], [th, rms, J, JpT, v, Lhat[:, 2]],
                           ["l_meas", "theta_prev", "centre"], ["theta", "residual_rms", "J", "J_pinv_T", "v0", "v_z"])

    # ---- batch evaluation -----------------------------------------------------------------
    @functools.lru_cache(maxsize=8)
    def _mapped(self, n_points: int) -> ca.Function:
        return self.f_kinematics.map(n_points, "serial")

    def evaluate_batch(self, thetas: np.ndarray, centre=None) -> dict[str, np.ndarray]:
        """Kinematics at many poses (N x 3, rad) through one mapped casadi.Function call."""
        thetas = np.asarray(thetas, dtype=float).reshape(-1, 3)
        N, n = thetas.shape[0], self.geometry.n_links
        out = self._mapped(N)(thetas.T, np.repeat(self._centre(centre)[:, None], N, axis=1))
        l = np.asarray(out[0]).T                                   # N x n
        J = np.asarray(out[1]).reshape(n, N, 3).transpose(1, 0, 2)   # N x n x 3
        uj = np.asarray(out[4]).reshape(n, N, 2).transpose(1, 0, 2)
        ac = np.asarray(out[5]).T
        return {"l": l, "J": J, "ujoint": uj, "sjoint_ac": ac}

    def feasible_batch(self, thetas: np.ndarray, centre=None, passive: bool = False):
        """(feasible mask, condition numbers) at N poses: stroke limits (and passive joint limits)."""
        g = self.geometry
        ev = self.evaluate_batch(thetas, centre)
        ok = np.all((ev["l"] >= g.length_min) & (ev["l"] <= g.length_max), axis=1)
        if passive:
            ok &= np.all(np.abs(ev["ujoint"]) <= g.ujoint_max, axis=(1, 2))
            ok &= np.all((ev["sjoint_ac"] >= g.sjoint_ac_min) & (ev["sjoint_ac"] <= g.sjoint_ac_max), axis=1)
        s = np.linalg.svd(ev["J"], compute_uv=False)
        with np.errstate(divide="ignore"):
            cond = np.where(s[:, -1] > 0, s[:, 0] / s[:, -1], np.inf)
        return ok, cond, ev["J"]


def condition_number(J: np.ndarray) -> float:
    """2-norm condition number of J (inf when rank deficient)."""
    s = np.linalg.svd(np.asarray(J, dtype=float), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 1e-14 * max(s[0], 1e-300) else math.inf


def is_singular(J: np.ndarray, condition_max: float = 50.0) -> bool:
    """True where the pose is singular or of low manipulability (cond(J) > condition_max, Sec. 3.3)."""
    return not condition_number(J) <= condition_max


def null_vector(J: np.ndarray) -> np.ndarray:
    """Unit null vector v0 of J^T (n = 4), sign chosen so that sum(v0) > 0."""
    U, s, _ = np.linalg.svd(np.asarray(J, dtype=float))
    v = U[:, -1]
    return v if v.sum() >= 0 else -v


def pinv_left(J: np.ndarray) -> np.ndarray:
    """J^+ = (J^T J)^-1 J^T (7.7), 3 x n."""
    J = np.asarray(J, dtype=float)
    return np.linalg.solve(J.T @ J, J.T)


def _vec3(theta, name: str) -> np.ndarray:
    arr = np.asarray(theta, dtype=float).ravel()
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ModelRangeError(f"{name}: expected 3 finite Euler angles (rad), got {np.asarray(theta).tolist()}")
    return arr


def _deg3(th) -> str:
    return ", ".join(f"{math.degrees(float(v)):.2f}" for v in np.asarray(th).ravel())


@functools.lru_cache(maxsize=4)
def _default_platform_cached(path: str) -> Platform:
    data = load_platform(path)
    return Platform(data.geometry, data)


def default_platform(path: str | os.PathLike | None = None) -> Platform:
    """The Platform of a data file (default data/platform.yaml; its content in ``.data``), cached."""
    p = Path(path) if path is not None else DEFAULT_PLATFORM_FILE
    return _default_platform_cached(str(p.resolve()))


def compile_function(fn: ca.Function, directory: str | os.PathLike | None = None, compiler: str = "gcc",
                     flags: Sequence[str] = ("-O2", "-fPIC", "-shared")) -> ca.Function:
    """C code-generate ``fn``, compile it (cached) and load it with ``casadi.external``."""
    return ca.external(fn.name(), str(compile_library(fn, directory, compiler, flags)))


def compile_library(fn: ca.Function, directory: str | os.PathLike | None = None, compiler: str = "gcc",
                    flags: Sequence[str] = ("-O2", "-fPIC", "-shared")) -> Path:
    """The cached shared library of ``fn`` (``anklecore.compiled``). Raises SolverError when no
    working C compiler is found (use ``fn`` itself then)."""
    return _compiled.compile_library(fn, cache_dir=directory, compiler=compiler, flags=flags)


NativeFunction = _compiled.NativeFunction  # moved to anklecore.compiled; kept importable here
