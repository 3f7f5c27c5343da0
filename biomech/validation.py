"""Validation of the ankle-foot model against published measurements (``data/validation/*.yaml``).

Each reference file holds one source (citation, DOI, what was read) and its checks: the quantity, the
pose or motion in our conventions (theta_a + = plantarflexion, theta_s + = inversion, knee flexion +,
degrees in the file), the reference value, its spread and the kind of spread. Every model number is
computed through the model's casadi Functions (``f_lengths``, ``f_static``, ``f_stiffness``,
``f_wrench_map``, ``f_foot_rotation``); nothing here re-implements the model.

Agreement ("agrees") is defined once, by the kind of spread (AGREEMENT_RULES):
  SD         |model - reference| <= 2 SD
  range, CI  lower <= model <= upper (the published range or 95 % confidence interval)
  tolerance  |model - reference| <= tolerance; the file states why (no spread was published)
  sign       the model quantity has the reference's sign (a direction all cited sources agree on)
  order      the listed model values increase strictly (a qualitative ordering)
A model quantity that cannot be computed (pose beyond the model range, no equilibrium) disagrees.

A check marked with the field used_for_parameters (true) holds data the model's parameters were set
from (e.g. a tension-onset angle that sets a rest length, data/model.yaml): it is calibration data,
not an independent test. It is evaluated and reported but counted apart (result key "calibration"),
never in "passed" and "total".

The passive moments, stiffnesses and rotations use the model without gravity, the quantity the
sources report (passive elastic moments, gravity of the foot removed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError
from anklecore.io import read_yaml
from anklecore.resources import data_path

VALIDATION_DIR = data_path("validation")
SCHEMA = "anklerehab.validation"

AGREEMENT_RULES = {
    "SD": "|model - reference| <= 2 SD",
    "range": "lower <= model <= upper (published range)",
    "CI": "lower <= model <= upper (95 % confidence interval)",
    "tolerance": "|model - reference| <= the stated tolerance (assumed, reason in the check's note)",
    "sign": "the model quantity has the reference sign (qualitative direction)",
    "order": "the listed model values increase strictly (qualitative ordering)",
}

# What each kind of check depends on in the model: the "why" of a disagreement unless the check
# names a structural limit of its own.
_GEOMETRY = ("the ligament attachment placements (data/attachments.yaml, our placements on the myo-sim bones) "
             "and the fixed talocrural/subtalar hinge axes")
_TISSUE = ("the ligament tissue data: rest lengths (data/model.yaml ligament_rest_length: published onset poses "
           "where usable, else the assumed range_end rule) and A, B (data/attachments.yaml: secondary literature "
           "values or mappings of linear stiffness, some assumed; each with its source)")
_PASSIVE = ("the ligament tissue data (rest lengths, A, B; see data/model.yaml, data/attachments.yaml) and the passive "
            "muscle-tendon forces "
            "(gait2392 parameters; the gastrocnemius tendon slack length sets the knee dependence); the model has "
            "no joint capsule, skin or cartilage resistance")


@dataclass(frozen=True)
class Kind:
    unit: str
    spreads: tuple[str, ...]
    fields: tuple[str, ...]  # required kind-specific fields
    depends_on: str


KINDS = {
    "ligament_length": Kind("mm", ("SD", "range", "CI", "tolerance"), ("ligament", "pose"), _GEOMETRY),
    "strain_change": Kind("%", ("SD", "range", "CI", "tolerance"), ("ligament", "from_pose", "to_pose"), _GEOMETRY),
    "length_variation": Kind("%", ("SD", "range", "CI", "tolerance"), ("ligament", "arc_deg"), _GEOMETRY),
    "length_change_sign": Kind("mm", ("sign",), ("ligament", "from_pose", "to_pose"), _GEOMETRY),
    "tension_onset": Kind("deg", ("range", "CI", "tolerance"), ("ligament", "arc_deg"), _TISSUE),
    "ligament_force": Kind("N", ("SD", "range", "CI", "tolerance"), ("ligament", "pose"), _TISSUE),
    "passive_moment": Kind("N m", ("SD", "range", "CI", "tolerance"), ("pose",), _PASSIVE),
    "stiffness": Kind("N m/rad", ("SD", "range", "CI", "tolerance"), ("pose", "component"), _PASSIVE),
    "stiffness_order": Kind("N m/rad", ("order",), ("items",), _PASSIVE),
    "rotation_under_moment": Kind("deg", ("SD", "range", "CI", "tolerance"), ("axis", "moment_Nm", "sense"), _PASSIVE),
}
COMPONENTS = ("ankle", "subtalar")
AXES = {"flexion": (0, np.array([1.0, 0.0, 0.0])), "inversion": (1, np.array([0.0, 1.0, 0.0]))}
SENSES = ("total", "positive", "negative")
DEFAULT_TAUT_N = 0.5
_SIGN_EPS_MM = 1e-3


# ---------------------------------------------------------------------------------------------
# Reference files: loading and schema checks
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Source:
    key: str
    citation: str
    doi: str | None
    url: str | None
    read: str
    file: str


@dataclass(frozen=True)
class Check:
    source: Source
    index: int
    name: str
    kind: str
    quantity: str
    unit: str
    reference: object
    spread: object
    spread_kind: str
    spec: dict  # the kind-specific fields (poses in degrees, as in the file)
    table_or_figure: str
    quote: str
    note: str
    structural_limit: str | None
    used_for_parameters: bool = False  # calibration data (module docstring)


def _where(path, i=None, name=None) -> str:
    return f"{path}" if i is None else f"{path}: checks[{i}] ({name})"


def _number(value, where, field, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DataFileError(f"{where}: field '{field}' = {value!r}, expected a finite number")
    if positive and not value > 0:
        raise DataFileError(f"{where}: field '{field}' = {value!r}, must be > 0")
    return float(value)


def _text(value, where, field, optional=False):
    if value is None and optional:
        return None
    if not isinstance(value, str) or not value.strip():
        raise DataFileError(f"{where}: field '{field}' = {value!r}, expected a non-empty text")
    return value.strip()


def _flag(value, where, field) -> bool:
    if not isinstance(value, bool):
        raise DataFileError(f"{where}: field '{field}' = {value!r}, expected true or false")
    return value


def _pose(value, where, field):
    if not isinstance(value, dict) or set(value) - {"theta_a_deg", "theta_s_deg"} or "theta_a_deg" not in value:
        raise DataFileError(f"{where}: field '{field}' = {value!r}, expected {{theta_a_deg: .., theta_s_deg: ..}}")
    return (_number(value["theta_a_deg"], where, f"{field}.theta_a_deg"),
            _number(value.get("theta_s_deg", 0.0), where, f"{field}.theta_s_deg"))


def _pair(value, where, field):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise DataFileError(f"{where}: field '{field}' = {value!r}, expected [lower, upper]")
    lo, hi = (_number(v, where, field) for v in value)
    return lo, hi


def _check_spec(kind: str, raw: dict, where: str) -> dict:
    spec = {}
    for field in KINDS[kind].fields:
        if field not in raw:
            raise DataFileError(f"{where}: missing field '{field}' (required for kind '{kind}')")
    if "ligament" in raw:
        spec["ligament"] = _text(raw["ligament"], where, "ligament")
    for field in ("pose", "from_pose", "to_pose"):
        if field in raw:
            spec[field] = _pose(raw[field], where, field)
    if "arc_deg" in raw:
        spec["arc_deg"] = _pair(raw["arc_deg"], where, "arc_deg")
        if spec["arc_deg"][0] == spec["arc_deg"][1]:
            raise DataFileError(f"{where}: field 'arc_deg' = {raw['arc_deg']!r}, the two ends must differ")
    spec["theta_s_deg"] = _number(raw.get("theta_s_deg", 0.0), where, "theta_s_deg")
    if "knee_deg" in raw and raw["knee_deg"] is not None:
        spec["knee_deg"] = _number(raw["knee_deg"], where, "knee_deg")
    if "taut_above_N" in raw:
        spec["taut_above_N"] = _number(raw["taut_above_N"], where, "taut_above_N", positive=True)
    if "component" in raw:
        if raw["component"] not in COMPONENTS:
            raise DataFileError(f"{where}: field 'component' = {raw['component']!r}, allowed: {', '.join(COMPONENTS)}")
        spec["component"] = raw["component"]
    if "axis" in raw:
        if raw["axis"] not in AXES:
            raise DataFileError(f"{where}: field 'axis' = {raw['axis']!r}, allowed: {', '.join(AXES)}")
        spec["axis"] = raw["axis"]
    if "moment_Nm" in raw:
        spec["moment_Nm"] = _number(raw["moment_Nm"], where, "moment_Nm", positive=True)
    if "sense" in raw:
        if raw["sense"] not in SENSES:
            raise DataFileError(f"{where}: field 'sense' = {raw['sense']!r}, allowed: {', '.join(SENSES)}")
        spec["sense"] = raw["sense"]
    if "hold_ankle_deg" in raw and raw["hold_ankle_deg"] is not None:
        spec["hold_ankle_deg"] = _number(raw["hold_ankle_deg"], where, "hold_ankle_deg")
    if "items" in raw:
        items = raw["items"]
        if not isinstance(items, list) or len(items) < 2:
            raise DataFileError(f"{where}: field 'items' = {items!r}, expected a list of >= 2 stiffness items")
        spec["items"] = []
        for j, item in enumerate(items):
            if not isinstance(item, dict):
                raise DataFileError(f"{where}: field 'items[{j}]' = {item!r}, expected a mapping")
            if item.get("component") not in COMPONENTS:
                raise DataFileError(f"{where}: field 'items[{j}].component' = {item.get('component')!r}, "
                                    f"allowed: {', '.join(COMPONENTS)}")
            knee = item.get("knee_deg")
            spec["items"].append({"pose": _pose(item.get("pose"), where, f"items[{j}].pose"),
                                  "component": item["component"],
                                  "knee_deg": None if knee is None else _number(knee, where, f"items[{j}].knee_deg")})
    return spec


def _parse_spread(kind, spread_kind, reference, spread, where):
    if spread_kind not in KINDS[kind].spreads:
        raise DataFileError(f"{where}: field 'spread_kind' = {spread_kind!r}, allowed for kind '{kind}': "
                            f"{', '.join(KINDS[kind].spreads)}")
    if spread_kind == "sign":
        if reference not in (1, -1) or spread is not None:
            raise DataFileError(f"{where}: field 'reference' = {reference!r} (spread {spread!r}), a sign check needs "
                                "reference +1 or -1 and spread null")
        return float(reference), None
    if spread_kind == "order":
        if reference != "increasing" or spread is not None:
            raise DataFileError(f"{where}: field 'reference' = {reference!r}, an order check needs "
                                "reference 'increasing' and spread null")
        return reference, None
    ref = _number(reference, where, "reference")
    if spread_kind in ("SD", "tolerance"):
        return ref, _number(spread, where, "spread", positive=True)
    lo, hi = _pair(spread, where, "spread")
    if lo > hi:
        raise DataFileError(f"{where}: field 'spread' = {spread!r}, lower bound above the upper bound")
    return ref, [lo, hi]


def load_reference_file(path) -> tuple[Source, list[Check]]:
    """One reference file, schema-checked; every problem is a ``DataFileError`` naming file, entry and field."""
    path = Path(path)
    data = read_yaml(path, "validation reference file")
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise DataFileError(f"{path}: field 'schema' = {None if not isinstance(data, dict) else data.get('schema')!r}, "
                            f"expected {SCHEMA!r}")
    if data.get("version") != 1:
        raise DataFileError(f"{path}: field 'version' = {data.get('version')!r}, supported: 1")
    src = data.get("source")
    if not isinstance(src, dict):
        raise DataFileError(f"{path}: field 'source' missing or not a mapping")
    source = Source(key=_text(src.get("key"), path, "source.key"),
                    citation=_text(src.get("citation"), path, "source.citation"),
                    doi=_text(src.get("doi"), path, "source.doi", optional=True),
                    url=_text(src.get("url"), path, "source.url", optional=True),
                    read=_text(src.get("read"), path, "source.read"), file=path.name)
    raw_checks = data.get("checks")
    if not isinstance(raw_checks, list) or not raw_checks:
        raise DataFileError(f"{path}: field 'checks' missing or empty")
    checks = []
    for i, raw in enumerate(raw_checks):
        if not isinstance(raw, dict):
            raise DataFileError(f"{path}: checks[{i}] is not a mapping")
        name = _text(raw.get("name"), _where(path, i, "?"), "name")
        where = _where(path, i, name)
        kind = raw.get("kind")
        if kind not in KINDS:
            raise DataFileError(f"{where}: field 'kind' = {kind!r}, allowed: {', '.join(KINDS)}")
        unit = raw.get("unit")
        if unit != KINDS[kind].unit:
            raise DataFileError(f"{where}: field 'unit' = {unit!r}, kind '{kind}' is in {KINDS[kind].unit!r}")
        reference, spread = _parse_spread(kind, raw.get("spread_kind"), raw.get("reference"), raw.get("spread"), where)
        if raw.get("spread_kind") == "tolerance" and not raw.get("note"):
            raise DataFileError(f"{where}: field 'note' missing: an assumed tolerance must say why")
        checks.append(Check(source=source, index=i, name=name, kind=kind,
                            quantity=_text(raw.get("quantity"), where, "quantity"), unit=unit,
                            reference=reference, spread=spread, spread_kind=raw["spread_kind"],
                            spec=_check_spec(kind, raw, where),
                            table_or_figure=_text(raw.get("table_or_figure"), where, "table_or_figure"),
                            quote=_text(raw.get("quote"), where, "quote"),
                            note=_text(raw.get("note"), where, "note", optional=True) or "",
                            structural_limit=_text(raw.get("structural_limit"), where, "structural_limit", optional=True),
                            used_for_parameters=_flag(raw.get("used_for_parameters", False), where, "used_for_parameters")))
    return source, checks


def load_references(directory=VALIDATION_DIR) -> tuple[list[Source], list[Check]]:
    directory = Path(directory)
    files = sorted(directory.glob("*.yaml"))
    if not files:
        raise DataFileError(f"{directory}: no validation reference files (*.yaml)")
    sources, checks, keys = [], [], {}
    for path in files:
        source, file_checks = load_reference_file(path)
        if source.key in keys:
            raise DataFileError(f"{path}: field 'source.key' = {source.key!r} is also used by {keys[source.key]}")
        keys[source.key] = path.name
        sources.append(source)
        checks += file_checks
    return sources, checks


# ---------------------------------------------------------------------------------------------
# Model quantities (all through the model's casadi Functions)
# ---------------------------------------------------------------------------------------------
def default_model_for_knee(knee_deg: float, overrides=None, attachments_file=None):
    """The default model (or a model file's, ``overrides``; a user's ``attachments_file``) at a knee
    angle, without gravity (cached by build_default_model)."""
    from biomech.model import build_default_model

    return build_default_model(knee_angle_deg=float(knee_deg), gravity_G=(0.0, 0.0, 0.0), overrides=overrides,
                               attachments_file=attachments_file)


class _Evaluator:
    def __init__(self, model_for_knee: Callable, knee_deg: float):
        self.model_for_knee = model_for_knee
        self.knee_deg = knee_deg
        self._models = {}

    def model(self, knee=None):
        knee = self.knee_deg if knee is None else float(knee)
        if knee not in self._models:
            self._models[knee] = self.model_for_knee(knee)
        return self._models[knee]

    @staticmethod
    def _q(model, pose):
        return model.check_pose(np.deg2rad(pose), "validation pose")

    def _lig(self, model, check):
        name = check.spec["ligament"]
        if name not in model.ligament_names:
            raise DataFileError(f"{_where(check.source.file, check.index, check.name)}: field 'ligament' = {name!r}, "
                                f"the model has: {', '.join(model.ligament_names)}")
        return model.ligament_names.index(name)

    def length_mm(self, model, k, pose):
        return 1e3 * float(np.asarray(model.f_lengths(self._q(model, pose), model.p_nominal)[0]).ravel()[k])

    def tension(self, model, k, pose):
        return float(np.asarray(model.f_static(self._q(model, pose), model.p_nominal)[0]).ravel()[k])

    def moment(self, model, pose):
        return float(np.asarray(model.f_static(self._q(model, pose), model.p_nominal)[2]).ravel()[0])

    def stiff(self, model, pose, component):
        K = np.asarray(model.f_stiffness(self._q(model, pose), model.p_nominal))
        i = COMPONENTS.index(component)
        return float(K[i, i])

    def evaluate(self, check: Check):
        """(model value, detail text)."""
        s = check.spec
        model = self.model(s.get("knee_deg"))
        if check.kind == "ligament_length":
            return self.length_mm(model, self._lig(model, check), s["pose"]), ""
        if check.kind in ("strain_change", "length_change_sign"):
            k = self._lig(model, check)
            a, b = self.length_mm(model, k, s["from_pose"]), self.length_mm(model, k, s["to_pose"])
            detail = f"model length {a:.2f} -> {b:.2f} mm"
            return (100.0 * (b / a - 1.0) if check.kind == "strain_change" else b - a), detail
        if check.kind == "length_variation":
            k = self._lig(model, check)
            lengths = [self.length_mm(model, k, (a, s["theta_s_deg"])) for a in np.linspace(*s["arc_deg"], 51)]
            return 100.0 * (max(lengths) - min(lengths)) / min(lengths), \
                f"model length {min(lengths):.2f}-{max(lengths):.2f} mm over the arc"
        if check.kind == "tension_onset":
            return self.onset(model, check)
        if check.kind == "ligament_force":
            return self.tension(model, self._lig(model, check), s["pose"]), "steady-state (static) tension"
        if check.kind == "passive_moment":
            return self.moment(model, s["pose"]), "generalised force about the talocrural axis, + = plantarflexing"
        if check.kind == "stiffness":
            return self.stiff(model, s["pose"], s["component"]), ""
        if check.kind == "stiffness_order":
            values = [self.stiff(self.model(it["knee_deg"]), it["pose"], it["component"]) for it in s["items"]]
            return values, ""
        if check.kind == "rotation_under_moment":
            return self.rotation(model, s)
        raise AnkleRehabError(f"unknown kind {check.kind!r}")  # schema-checked; cannot happen

    def onset(self, model, check):
        """The ankle angle from which the ligament stays taut to the end of the arc (scanned from arc[0])."""
        s = check.spec
        k = self._lig(model, check)
        threshold = s.get("taut_above_N", DEFAULT_TAUT_N)
        angles = np.linspace(s["arc_deg"][0], s["arc_deg"][1], int(abs(s["arc_deg"][1] - s["arc_deg"][0]) * 2) + 1)
        taut = [self.tension(model, k, (a, s["theta_s_deg"])) > threshold for a in angles]
        if not taut[-1]:
            return None, f"slack at the end of the arc ({angles[-1]:+.0f} deg)"
        slack = [i for i, t in enumerate(taut) if not t]
        if not slack:
            return float(angles[0]), "taut over the whole arc"
        return float(angles[slack[-1] + 1]), ""

    def rotation(self, model, s):
        column, axis = AXES[s["axis"]]
        hold = s.get("hold_ankle_deg")
        angles = {}
        for sign in ((1.0, -1.0) if s["sense"] == "total" else ((1.0,) if s["sense"] == "positive" else (-1.0,))):
            q = equilibrium_under_moment(model, sign * s["moment_Nm"] * axis,
                                         None if hold is None else float(np.deg2rad(hold)))
            if q is None:
                return None, f"no equilibrium inside the model range at {sign * s['moment_Nm']:+g} N m"
            R = np.asarray(model.f_foot_rotation(q))
            from biomech.kinematics import euler_xyz_from_R_np

            angles[sign] = float(np.rad2deg(euler_xyz_from_R_np(R[None])[0][column]))
        detail = ", ".join(f"{'XY'[column]} = {a:+.1f} deg at {sg * s['moment_Nm']:+g} N m" for sg, a in angles.items())
        if s["sense"] == "total":
            return angles[1.0] - angles[-1.0], detail
        return (angles[1.0] if s["sense"] == "positive" else -angles[-1.0]), detail


def equilibrium_under_moment(model, moment_G, hold_ankle: float | None = None, steps: int = 8):
    """Static pose (activation 0) under a pure external moment on the foot (N m, in G), by continuation
    from neutral; with ``hold_ankle`` the ankle angle is held (a footplate) and only theta_s is free.
    None when no equilibrium is found inside the model range."""
    import scipy.optimize

    q_sym = ca.MX.sym("q", 2)
    w = ca.MX.sym("w", 6)
    Q = model.f_static(q_sym, model.p_nominal)[2] + ca.mtimes(model.f_wrench_map(q_sym), w)
    residual = ca.Function("residual", [q_sym, w], [Q])
    jac = ca.Function("residual_jacobian", [q_sym, w], [ca.jacobian(Q, q_sym)])
    free = [0, 1] if hold_ankle is None else [1]
    q = np.array([0.0 if hold_ankle is None else hold_ankle, 0.0])
    for scale in np.linspace(0.0, 1.0, steps + 1)[1:]:
        wv = np.concatenate([np.zeros(3), scale * np.asarray(moment_G, float)])

        def full(x):
            qq = q.copy()
            qq[free] = x
            return qq

        sol = scipy.optimize.root(lambda x: np.asarray(residual(full(x), wv)).ravel()[free], q[free],
                                  jac=lambda x: np.asarray(jac(full(x), wv))[np.ix_(free, free)], method="hybr")
        q_new = full(sol.x)
        if not sol.success or np.max(np.abs(np.asarray(residual(q_new, wv)).ravel()[free])) > 1e-6:
            return None
        if np.any(q_new < model.q_lower - 1e-9) or np.any(q_new > model.q_upper + 1e-9):
            return None
        q = q_new
    return q


# ---------------------------------------------------------------------------------------------
# Agreement and the whole suite
# ---------------------------------------------------------------------------------------------
def agrees(model_value, reference, spread, spread_kind: str) -> bool:
    """The one definition of agreement (module docstring, AGREEMENT_RULES)."""
    if model_value is None:
        return False
    if spread_kind == "order":
        return all(b > a for a, b in zip(model_value, model_value[1:]))
    if spread_kind == "sign":
        return abs(model_value) > _SIGN_EPS_MM and math.copysign(1.0, model_value) == reference
    if spread_kind == "SD":
        return abs(model_value - reference) <= 2.0 * spread
    if spread_kind == "tolerance":
        return abs(model_value - reference) <= spread
    lo, hi = spread
    return lo <= model_value <= hi


def _why(check: Check, model_value, ev: "_Evaluator") -> str:
    if check.structural_limit:
        return f"structural limit of the model: {check.structural_limit}"
    if check.kind == "tension_onset":
        # A ligament that shortens along the scan cannot tense whatever its rest length: geometry.
        model = ev.model(check.spec.get("knee_deg"))
        k = ev._lig(model, check)
        start, end = ((a, check.spec["theta_s_deg"]) for a in check.spec["arc_deg"])
        if ev.length_mm(model, k, end) <= ev.length_mm(model, k, start):
            return ("the model's ligament shortens in this direction, so no rest length can make it tense there; "
                    "it depends on " + _GEOMETRY)
    if model_value is None:
        return "the model quantity could not be computed (see note); it depends on " + KINDS[check.kind].depends_on
    return "depends on " + KINDS[check.kind].depends_on


def _round(v):
    if v is None:
        return None
    if isinstance(v, list):
        return [_round(x) for x in v]
    return float(f"{v:.4g}")


def run_validation(directory=VALIDATION_DIR, knee_deg: float | None = None,
                   model_for_knee: Callable | None = None, curves: bool = True) -> dict:
    """Evaluate every check in ``directory``. ``knee_deg``: knee flexion (deg) for the checks that do
    not state one (default: data/model.yaml's knee angle). Returns the result dict (``checks``,
    ``passed``, ``total``, ``sources``, plus ``source_list``, ``agreement``, ``knee_deg`` and, with
    ``curves``, the model curves for the plots)."""
    from biomech.model import load_model_constants

    sources, checks = load_references(directory)
    if knee_deg is None:
        knee_deg = float(np.rad2deg(load_model_constants().knee_angle))
    ev = _Evaluator(model_for_knee or default_model_for_knee, float(knee_deg))
    out = []
    for check in checks:
        value, detail = ev.evaluate(check)
        ok = agrees(value, check.reference, check.spread, check.spread_kind)
        note = "; ".join(t for t in (detail, check.note) if t)
        if check.structural_limit:
            note = f"{note}; STRUCTURAL LIMIT: {check.structural_limit}" if note else f"STRUCTURAL LIMIT: {check.structural_limit}"
        out.append({
            "name": check.name, "source": check.source.citation, "source_key": check.source.key,
            "file": check.source.file, "kind": check.kind, "quantity": check.quantity, "unit": check.unit,
            "model": _round(value), "reference": check.reference, "spread": check.spread,
            "spread_kind": check.spread_kind, "agrees": bool(ok), "note": note,
            "why_not": None if ok else _why(check, value, ev), "where_read": check.table_or_figure,
            "used_for_parameters": check.used_for_parameters,
        })
    independent = [c for c in out if not c["used_for_parameters"]]
    calibration = [c for c in out if c["used_for_parameters"]]
    used = sorted({c["source_key"] for c in independent})
    result = {
        "checks": out, "passed": sum(c["agrees"] for c in independent), "total": len(independent),
        "sources": len(used),
        "calibration": {"passed": sum(c["agrees"] for c in calibration), "total": len(calibration),
                        "names": [c["name"] for c in calibration]},
        "knee_deg": float(knee_deg), "agreement": AGREEMENT_RULES,
        "source_list": [{"key": s.key, "citation": s.citation, "doi": s.doi, "url": s.url, "read": s.read,
                         "file": s.file} for s in sources],
    }
    if curves:
        result["curves"] = _curves(ev, checks)
    return result


def _curves(ev: _Evaluator, checks) -> dict:
    """Model curves for the plots: lengths of the ligaments with sources, passive moments per knee angle."""
    model = ev.model()
    ligaments = sorted({c.spec["ligament"] for c in checks if c.kind in ("ligament_length", "strain_change")}
                       & set(model.ligament_names))
    a = np.linspace(-25.0, 40.0, 66)
    s = np.linspace(-10.0, 20.0, 31)
    f = model.f_lengths.map(a.size)
    L_a = 1e3 * np.asarray(f(np.vstack([np.deg2rad(a), np.zeros_like(a)]), model.p_nominal)[0])
    f = model.f_lengths.map(s.size)
    L_s = 1e3 * np.asarray(f(np.vstack([np.zeros_like(s), np.deg2rad(s)]), model.p_nominal)[0])
    lengths = {n: {"theta_a_deg": a.tolist(), "vs_theta_a_mm": L_a[model.ligament_names.index(n)].tolist(),
                   "theta_s_deg": s.tolist(), "vs_theta_s_mm": L_s[model.ligament_names.index(n)].tolist()}
               for n in ligaments}
    knees = sorted({c.spec.get("knee_deg", ev.knee_deg) for c in checks if c.kind == "passive_moment"} | {ev.knee_deg})
    moments = {}
    for knee in knees:
        m = ev.model(knee)
        f = m.f_static.map(a.size)
        Q = np.asarray(f(np.vstack([np.deg2rad(a), np.zeros_like(a)]), m.p_nominal)[2])
        moments[f"{knee:g}"] = Q[0].tolist()
    return {"lengths": lengths, "moment_theta_a_deg": a.tolist(), "moment_Nm": moments}


# ---------------------------------------------------------------------------------------------
# Report: Markdown and plots
# ---------------------------------------------------------------------------------------------
def _fmt(v, unit=""):
    if v is None:
        return "n/a"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, str):
        return v
    return f"{v:.3g}"


def _fmt_ref(c):
    if c["spread_kind"] == "sign":
        return "increase (+)" if c["reference"] > 0 else "decrease (-)"
    if c["spread_kind"] == "order":
        return "increasing"
    if c["spread_kind"] == "SD":
        return f"{_fmt(c['reference'])} ± {_fmt(c['spread'])} SD"
    if c["spread_kind"] == "tolerance":
        return f"{_fmt(c['reference'])} ± {_fmt(c['spread'])} (assumed)"
    return f"{_fmt(c['reference'])} [{_fmt(c['spread'][0])}, {_fmt(c['spread'][1])}] {c['spread_kind']}"


def markdown_report(result: dict, figures=()) -> str:
    cal = result.get("calibration", {"passed": 0, "total": 0})
    lines = ["# Model validation against published measurements", "",
             f"{result['passed']} of {result['total']} checks agree, from {result['sources']} sources "
             f"(knee flexion {result['knee_deg']:g} deg where a check states none). "
             "Produced by `anklerehab validate`; reference data in `data/validation/`.", ""]
    if cal["total"]:
        lines += [f"Not counted: {cal['passed']} of {cal['total']} further checks agree whose data set model "
                  "parameters (`used_for_parameters`; calibration data, not independent).", ""]
    lines += [
             "## What \"agrees\" means", ""]
    lines += [f"- **{k}**: {v}" for k, v in result["agreement"].items()]
    lines += ["- a model quantity that cannot be computed disagrees.", "",
              "Passive moments, stiffnesses and rotations are computed without gravity; poses are in the model's "
              "conventions (theta_a + = plantarflexion, theta_s + = inversion). The model is evaluated as it is: "
              "no parameter was fitted to these data, except the calibration checks marked below.", "", "## All checks", "",
              "| # | check | source | model | reference | unit | agrees |", "|---|---|---|---|---|---|---|"]
    for i, c in enumerate(result["checks"], 1):
        cal_note = " (calibration data, not independent)" if c.get("used_for_parameters") else ""
        lines.append(f"| {i} | {c['name']}{cal_note} | {c['source_key']} | {_fmt(c['model'])} | {_fmt_ref(c)} | "
                     f"{c['unit']} | {'yes' if c['agrees'] else '**no**'} |")
    bad = [c for c in result["checks"] if not c["agrees"]]
    lines += ["", f"## Disagreements ({len(bad)}) and why", ""]
    for c in bad:
        lines.append(f"- **{c['name']}** ({c['source_key']}): model {_fmt(c['model'])} vs {_fmt_ref(c)} {c['unit']}. "
                     f"Why: {c['why_not']}.")
    lines += ["", "## Notes per check", ""]
    for i, c in enumerate(result["checks"], 1):
        if c["note"]:
            lines.append(f"{i}. {c['name']}: {c['note']} (read: {c['where_read']})")
    lines += ["", "## Sources", ""]
    for s in result["source_list"]:
        doi = f" doi:{s['doi']}." if s["doi"] else ""
        lines.append(f"- `{s['key']}` ({s['file']}): {s['citation']}.{doi} Read: {s['read']}")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures]
    return "\n".join(lines) + "\n"


def write_plots(result: dict, checks_dir=VALIDATION_DIR, out_dir=".") -> list[str]:
    """Ligament lengths against angle with the reference points (error bars = the agreement band), and
    passive moment-angle curves per knee angle against the references. Returns the written paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    _, checks = load_references(checks_dir)
    curves = result["curves"]
    written = []
    names = list(curves["lengths"])
    if names:
        fig, axes = plt.subplots(len(names), 2, figsize=(10, 3.4 * len(names)), squeeze=False)
        for row, name in zip(axes, names):
            cur = curves["lengths"][name]
            row[0].plot(cur["theta_a_deg"], cur["vs_theta_a_mm"], lw=2, label="model (theta_s = 0)")
            row[1].plot(cur["theta_s_deg"], cur["vs_theta_s_mm"], lw=2, label="model (theta_a = 0)")
            for c in checks:
                if c.kind != "ligament_length" or c.spec["ligament"] != name:
                    continue
                a, s = c.spec["pose"]
                err = _error_bar(c)
                ax = row[1] if (a == 0 and s != 0) else row[0]
                ax.errorbar(s if ax is row[1] else a, c.reference, yerr=err, fmt="o", capsize=4,
                            label=f"{c.source.key}: {c.name}")
            row[0].set_xlabel("theta_a [deg] (+ = plantarflexion)")
            row[1].set_xlabel("theta_s [deg] (+ = inversion)")
            for ax in row:
                ax.set_ylabel(f"{name} length [mm]")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=6)
        fig.suptitle("Ligament lengths: model vs published (error bars: agreement band)")
        written.append(_save(fig, out_dir / "ligament_lengths.png"))
    strain = [c for c in checks if c.kind == "strain_change" and c.spec["ligament"] in curves["lengths"]
              and c.spec["from_pose"] == (0.0, 0.0) and c.spec["to_pose"][1] == 0.0]
    if strain:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for i, name in enumerate(sorted({c.spec["ligament"] for c in strain})):
            cur = curves["lengths"][name]
            a, L = np.asarray(cur["theta_a_deg"]), np.asarray(cur["vs_theta_a_mm"])
            ax.plot(a, 100.0 * (L / np.interp(0.0, a, L) - 1.0), color=f"C{i}", lw=2, label=f"model {name}")
            for c in strain:
                if c.spec["ligament"] == name:
                    ax.errorbar(c.spec["to_pose"][0], c.reference, yerr=_error_bar(c), fmt="o", color=f"C{i}",
                                capsize=4, mfc="none")
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_xlabel("theta_a [deg] (+ = plantarflexion), theta_s = 0")
        ax.set_ylabel("strain from neutral [%]")
        ax.set_title("Length change from neutral: model vs references\n(points: reference values, bars: agreement band)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        written.append(_save(fig, out_dir / "ligament_strain.png"))
    fig, ax = plt.subplots(figsize=(7, 5))
    for i, (knee, M) in enumerate(curves["moment_Nm"].items()):
        color = f"C{i}"
        ax.plot(curves["moment_theta_a_deg"], M, color=color, lw=2, label=f"model, knee {knee} deg")
        for c in checks:
            if c.kind == "passive_moment" and f"{c.spec.get('knee_deg', result['knee_deg']):g}" == knee:
                ax.errorbar(c.spec["pose"][0], c.reference, yerr=_error_bar(c), fmt="s", color=color, capsize=4,
                            mfc="none")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_xlabel("theta_a [deg] (+ = plantarflexion), theta_s = 0")
    ax.set_ylabel("passive moment [N m] (+ = plantarflexing)")
    ax.set_title("Passive moment-angle: model (lines) vs references (squares, agreement band)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    written.append(_save(fig, out_dir / "passive_moment.png"))
    return written


def _save(fig, path: Path) -> str:
    """Lay out, write atomically and close one plot; its path."""
    import matplotlib.pyplot as plt

    from anklecore.io import save_figure_atomic

    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
    return str(path)


def _error_bar(c: Check):
    if c.spread_kind == "SD":
        return 2.0 * c.spread
    if c.spread_kind == "tolerance":
        return c.spread
    lo, hi = c.spread
    return [[max(c.reference - lo, 0.0)], [max(hi - c.reference, 0.0)]]


def write_report(result: dict, out_dir, directory=VALIDATION_DIR, plots: bool = True) -> list[str]:
    """Write DIR/validation.json (the result without the curves), the PNG plots and DIR/validation.md,
    each atomically. Returns the paths written."""
    from anklecore.io import write_json_atomic, write_text_atomic

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = write_plots(result, directory, out_dir) if plots else []
    files = [str(out_dir / "validation.json"), str(out_dir / "validation.md"), *figures]
    summary = {k: v for k, v in result.items() if k != "curves"} | {"files": files}
    write_json_atomic(out_dir / "validation.json", summary)
    write_text_atomic(out_dir / "validation.md", markdown_report(result, figures))
    return files
