"""The model's parameters: one immutable table under one naming scheme, and model files.

Every value of the ankle-foot model that a user can see or change has one dotted name, the same in
``anklerehab model info --json``, in a model file, in sensitivity options and reports:

  ``ligaments.NAME.rest_length_m``, ``.A_N``, ``.B`` (the law (5.2)), ``.origin_x_m`` ... ``.insertion_z_m``
      (the path's end points in G at the neutral pose), ``.lambda1``, ``.relaxation_time_s``;
  ``muscles.NAME.F_max_N``, ``.tendon_slack_length_m``, ``.optimal_fiber_length_m``, ``.pennation_rad``,
      ``.max_contraction_velocity`` (optimal lengths per second);
  model-wide: the keys of data/model.yaml, e.g. ``knee_deg``, ``ligament_force_cap_N``.

The entries marked ``in_p`` form the CasADi parameter vector ``p`` of biomech.model, in table order;
:class:`ParameterTable` gives their indices by name, so no code needs a position.

A model file (YAML) overrides any of these values by the same nested keys, e.g.::

    ligaments: {CFL: {rest_length_m: 0.0275, A_N: 10}}
    muscles: {SOL: {tendon_slack_length_m: 0.27}}
    knee_deg: 30

A value is a number (or a list for vector entries) or ``{value: ..., source: "..."}``.
:func:`load_model_file` checks names, types and ranges; biomech.model checks what needs the geometry.
"""
from __future__ import annotations

import difflib
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from anklecore.errors import DataFileError, ModelRangeError
from anklecore.schema import show
from anklecore.io import read_yaml
from geometry.attachments import OPTIONAL_PARAMS, PARAM_RULES

GROUPS = ("ligaments", "muscles")


@dataclass(frozen=True)
class FieldSpec:
    """One kind of value: its unit, allowed range and whether it is an entry of ``p``."""

    name: str
    unit: str
    low: float
    high: float
    low_inclusive: bool = False
    in_p: bool = True
    size: int = 1  # > 1: a vector value (model-wide entries only)

    def allowed(self) -> str:
        return f"{'[' if self.low_inclusive else '('}{self.low:g}, {self.high:g}]"

    def admits(self, v: float) -> bool:
        return math.isfinite(v) and (v >= self.low if self.low_inclusive else v > self.low) and v <= self.high


def _rule(kind: str, name: str, in_p: bool = True) -> FieldSpec:
    rules = {**PARAM_RULES[kind], **OPTIONAL_PARAMS[kind]}
    unit, low, high, inclusive = rules[name]
    return FieldSpec(name, unit, low, high, inclusive, in_p)


# Per-element fields, in the order of p within an element. Units and ranges are those of the
# attachment data (geometry.attachments.PARAM_RULES); end points are model values.
LIGAMENT_FIELDS = tuple(_rule("ligament", n) for n in ("rest_length_m", "A_N", "B"))
MUSCLE_FIELDS = tuple(_rule("muscle", n) for n in
                      ("F_max_N", "tendon_slack_length_m", "optimal_fiber_length_m", "pennation_rad"))
ENDPOINT_FIELDS = tuple(FieldSpec(f"{end}_{axis}_m", "m", -1.0, 1.0, low_inclusive=True)
                        for end in ("origin", "insertion") for axis in "xyz")
# Per-element values fixed in the compiled Functions (not in p).
LIGAMENT_FIXED_FIELDS = tuple(_rule("ligament", n, in_p=False) for n in ("lambda1", "relaxation_time_s"))
MUSCLE_FIXED_FIELDS = (_rule("muscle", "max_contraction_velocity", in_p=False),)
# Model-wide values: the keys of data/model.yaml (dotted for nested ones), in its units.
MODEL_FIELDS = (
    FieldSpec("knee_deg", "deg", 0.0, 120.0, low_inclusive=True, in_p=False),  # myo-sim's knee range
    FieldSpec("ligament_force_cap_N", "N", 0.0, 1e5, in_p=False),
    FieldSpec("gravity_G_mps2", "m/s^2", -100.0, 100.0, low_inclusive=True, in_p=False, size=3),
    FieldSpec("ligament_relaxation_reference_strain", "1", 0.0, 0.5, in_p=False),
    FieldSpec("ligament_rest_length.end_range_strain", "1", 0.0, 0.5, low_inclusive=True, in_p=False),
)
FIELDS = MappingProxyType({
    "ligaments": MappingProxyType({f.name: f for f in LIGAMENT_FIELDS + ENDPOINT_FIELDS + LIGAMENT_FIXED_FIELDS}),
    "muscles": MappingProxyType({f.name: f for f in MUSCLE_FIELDS + MUSCLE_FIXED_FIELDS}),
    "model": MappingProxyType({f.name: f for f in MODEL_FIELDS}),
})
# The fields of p that change the static response (thesis Sec. 6.2), and the rest lengths among them.
STATIC_FIELDS = tuple(f.name for f in LIGAMENT_FIELDS + MUSCLE_FIELDS)
REST_LENGTH_FIELDS = ("rest_length_m", "tendon_slack_length_m")


def element_key(group: str, element: str, field_name: str) -> str:
    return f"{group}.{element}.{field_name}"


def field_of(name: str) -> str:
    """``"ligaments.CFL.rest_length_m"`` -> ``"rest_length_m"`` (a name without dots: itself)."""
    return name.rsplit(".", 1)[-1] if name.startswith(GROUPS) else name


def closest(name: str, known: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the closest known name, or ``""``."""
    match = difflib.get_close_matches(name, list(known), n=1, cutoff=0.5)
    return f" (did you mean {match[0]!r}?)" if match else ""


@dataclass(frozen=True)
class Parameter:
    """One named model value with its unit and provenance."""

    name: str
    value: Any  # float, or a tuple of floats for vector fields
    unit: str
    source: str
    group: str  # "ligaments", "muscles" or "model"
    element: str = ""  # element name, "" for model-wide values
    field: str = ""
    in_p: bool = False


@dataclass(frozen=True, eq=False)
class ParameterTable:
    """The model's parameters in order; those with ``in_p`` are the CasADi vector ``p`` in this order."""

    entries: tuple[Parameter, ...]
    _by_name: Mapping[str, Parameter] = field(init=False, repr=False)
    _p_index: Mapping[str, int] = field(init=False, repr=False)

    def __post_init__(self):
        by_name = {e.name: e for e in self.entries}
        if len(by_name) != len(self.entries):
            raise ValueError("ParameterTable: duplicate names")
        object.__setattr__(self, "_by_name", MappingProxyType(by_name))
        p = [e.name for e in self.entries if e.in_p]
        object.__setattr__(self, "_p_index", MappingProxyType({n: i for i, n in enumerate(p)}))

    def __reduce__(self):  # the look-up tables follow from the entries (and are not picklable proxies)
        return (ParameterTable, (self.entries,))

    # -- lookup ----------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._by_name)

    @property
    def p_names(self) -> tuple[str, ...]:
        return tuple(self._p_index)

    def __contains__(self, name) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Parameter:
        try:
            return self._by_name[name]
        except KeyError:
            raise ModelRangeError(f"unknown model parameter {name!r}{closest(name, self._by_name)}; "
                                  f"names look like ligaments.CFL.rest_length_m, muscles.SOL.F_max_N, knee_deg") from None

    def index(self, name: str) -> int:
        """Position of ``name`` in ``p``."""
        if name not in self._p_index:
            self[name]  # unknown: raises with a suggestion
            raise ModelRangeError(f"model parameter {name!r} is fixed in the model's Functions, not an entry of p")
        return self._p_index[name]

    def indices(self, group: str, element: str, fields: Sequence[str]) -> tuple[int, ...]:
        return tuple(self.index(element_key(group, element, f)) for f in fields)

    def pick(self, p, group: str, element: str, fields: Sequence[str]) -> tuple:
        """The entries ``fields`` of one element from a parameter vector ``p`` (numbers or CasADi)."""
        return tuple(p[i] for i in self.indices(group, element, fields))

    def vector(self) -> np.ndarray:
        """The nominal ``p`` (read-only)."""
        a = np.array([float(e.value) for e in self.entries if e.in_p], dtype=float)
        a.flags.writeable = False
        return a

    def values(self, group: str, elements: Sequence[str], field_name: str) -> np.ndarray:
        """One field of several elements as a read-only array."""
        a = np.array([float(self[element_key(group, e, field_name)].value) for e in elements], dtype=float)
        a.flags.writeable = False
        return a

    def nested(self) -> dict:
        """Plain data shaped like a model file: ``{key: {value, unit, source}}`` and
        ``{"ligaments": {NAME: {field: {...}}}, "muscles": ...}``."""
        out: dict = {}
        for e in self.entries:
            v = list(e.value) if isinstance(e.value, tuple) else e.value
            rec = {"value": v, "unit": e.unit, "source": e.source}
            if e.group == "model":
                head, _, sub = e.name.partition(".")
                if sub:
                    out.setdefault(head, {})[sub] = rec
                else:
                    out[e.name] = rec
            else:
                out.setdefault(e.group, {}).setdefault(e.element, {})[e.field] = rec
        return out


# ------------------------------------------------------------------------------------------------
# model files
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelOverrides:
    """Values set by a model file: ``items`` are (name, value, source) sorted by name; hashable, so
    ``build_default_model(overrides=...)`` stays cached."""

    items: tuple[tuple[str, Any, str], ...] = ()
    path: str = ""
    # a subject's anatomy and attachments (geometry.subject; mesh paths absolute), as canonical JSON
    # text so the overrides stay hashable; "" for the default anatomy
    subject: str = ""

    def __post_init__(self):
        object.__setattr__(self, "items", tuple(sorted(self.items)))

    def __bool__(self) -> bool:
        return bool(self.items) or bool(self.subject)

    def __contains__(self, name) -> bool:
        return any(n == name for n, _, _ in self.items)

    def get(self, name: str, default=None):
        for n, v, _ in self.items:
            if n == name:
                return v
        return default

    def source(self, name: str) -> str:
        for n, _, s in self.items:
            if n == name:
                return s
        return ""

    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _, _ in self.items)

    def without(self, name: str) -> "ModelOverrides":
        return ModelOverrides(tuple(i for i in self.items if i[0] != name), self.path, self.subject)

    def elements(self, group: str) -> tuple[str, ...]:
        """Elements of ``group`` with at least one value set."""
        return tuple(dict.fromkeys(n.split(".")[1] for n, _, _ in self.items if n.startswith(group + ".")))

    def error(self, name: str, value, message: str) -> DataFileError:
        return DataFileError(f"model file {self.path}: {name} = {value!r}: {message}")


# --- model files: a JSON schema generated from FIELDS, messages in the model file's words ---------
def _number_schema(spec: FieldSpec) -> dict:
    num = {"type": "number", ("minimum" if spec.low_inclusive else "exclusiveMinimum"): spec.low,
           "maximum": spec.high, "unit": spec.unit}
    if spec.size == 1:
        return num
    return {"type": "array", "items": num, "minItems": spec.size, "maxItems": spec.size}


def value_schema(spec: FieldSpec) -> dict:
    """One settable value: bare, or ``{value, source, unit}`` as ``model info --json`` prints it."""
    units = [spec.unit] + ([int(spec.unit)] if spec.unit.isdigit() else [])   # YAML reads `unit: 1` as 1
    entry = {"type": "object", "required": ["value"], "additionalProperties": False,
             "properties": {"value": _number_schema(spec), "source": {"type": ["string", "null"]},
                            "unit": {"enum": units}}}
    return {"if": {"type": "object"}, "then": entry, "else": _number_schema(spec)}


def _nested_heads() -> dict[str, dict[str, FieldSpec]]:
    heads: dict[str, dict[str, FieldSpec]] = {}
    for name, spec in FIELDS["model"].items():
        if "." in name:
            head, sub = name.split(".", 1)
            heads.setdefault(head, {})[sub] = spec
    return heads


def _top_keys() -> list[str]:
    return sorted(set(GROUPS) | {n for n in FIELDS["model"] if "." not in n} | set(_nested_heads())
                  | {"description", "subject"})


@functools.lru_cache(maxsize=8)
def _model_file_schema(elements: tuple[tuple[str, tuple[str, ...]], ...]) -> dict:
    known = dict(elements)
    # subject: a subject's geometry ('anklerehab model import'), checked when the model is built (geometry.subject)
    props: dict[str, Any] = {"description": {}, "subject": {"type": "object"}}
    for group in GROUPS:
        element = {"type": "object", "additionalProperties": False,
                   "properties": {f: value_schema(spec) for f, spec in FIELDS[group].items()}}
        props[group] = {"type": "object", "additionalProperties": False,
                        "properties": {name: element for name in known.get(group, ())}}
    for name, spec in FIELDS["model"].items():
        props[name] = value_schema(spec)
    for head, subs in _nested_heads().items():
        props[head] = {"type": "object", "additionalProperties": False,
                       "properties": {sub: value_schema(spec) for sub, spec in subs.items()}}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "anklerehab model file",
            "type": "object", "additionalProperties": False, "properties": props}


def model_file_schema(elements: Mapping[str, Sequence[str]]) -> dict:
    """The JSON schema of a model file for a model with these element names (per group), generated
    from FIELDS: the one definition of every settable name, unit and range."""
    return _model_file_schema(tuple((g, tuple(elements.get(g, ()))) for g in GROUPS))


def _at(data, path):
    for k in path:
        data = data[k]
    return data


def _unknown(path: Sequence, elements: Mapping[str, Sequence[str]]) -> str | None:
    """The message for the first key along ``path`` that a model file cannot have, or None."""
    model_fields, heads = FIELDS["model"], _nested_heads()
    if not path:
        return None
    key = str(path[0])
    if key in GROUPS:
        if len(path) > 1 and str(path[1]) not in elements[key]:
            name = str(path[1])
            return (f"{key}.{name}: unknown {key[:-1]}{closest(name, elements[key])}; "
                    f"known: {', '.join(elements[key])}")
        if len(path) > 2 and str(path[2]) not in FIELDS[key]:
            fname, fields = str(path[2]), FIELDS[key]
            return (f"{element_key(key, str(path[1]), fname)}: unknown field{closest(fname, fields)}; "
                    f"allowed: {', '.join(fields)}")
        return None
    if key in model_fields or key in ("description", "subject"):
        return None
    if key in heads:
        if len(path) > 1 and str(path[1]) not in heads[key]:
            full = f"{key}.{path[1]}"
            return f"{full}: unknown key{closest(full, model_fields)}; allowed: {', '.join(model_fields)}"
        return None
    top = _top_keys()
    return (f"{key}: not a value a model file can set{closest(key, top)}; allowed: {', '.join(top)} "
            "(the keys of 'anklerehab model info --json')")


def _field_at(path: Sequence) -> tuple[str, FieldSpec, tuple] | None:
    """(dotted name, spec, the rest of the path inside the value) of a path into a settable value."""
    key = str(path[0]) if path else ""
    if key in GROUPS and len(path) >= 3:
        return element_key(key, str(path[1]), str(path[2])), FIELDS[key][str(path[2])], tuple(path[3:])
    if key in FIELDS["model"]:
        return key, FIELDS["model"][key], tuple(path[1:])
    heads = _nested_heads()
    if key in heads and len(path) >= 2:
        return f"{key}.{path[1]}", heads[key][str(path[1])], tuple(path[2:])
    return None


def _model_file_message(file: str, data, elements: Mapping[str, Sequence[str]], problem) -> str:
    """A schema problem of a model file in the words of its messages (file, dotted name, value,
    unit and allowed range; a "did you mean" hint for an unknown name)."""
    head = f"model file {file}: "
    p = problem.path
    if problem.keyword == "additionalProperties" and isinstance(problem.value, Mapping):
        allowed = set(problem.schema.get("properties", {}))
        extra = next(k for k in problem.value if k not in allowed)
        found = _unknown(p + (extra,), elements)
        if found is not None:
            return head + found
    else:
        found = _unknown(p, elements)
        if found is not None:
            return head + found
    if p and str(p[0]) == "description":
        return head + f"description {problem.text}"
    located = _field_at(p)
    if located is None:   # a group, element or nested mapping of the wrong type
        raw = _at(data, p)
        if not p:
            return head + f"expected a mapping of model values (e.g. 'knee_deg: 30'), got {type(raw).__name__}"
        key = str(p[0])
        if key in GROUPS and len(p) == 1:
            return head + f"{key} = {show(raw)}: expected a mapping NAME: {{field: value}}"
        if key in GROUPS:
            return head + (f"{key}.{p[1]} = {show(raw)}: expected a mapping field: value, "
                           f"fields: {', '.join(FIELDS[key])}")
        return head + f"{key} = {show(raw)}: expected a mapping, keys: {', '.join(_nested_heads()[key])}"
    full, spec, rest = located
    raw = _at(data, p[:len(p) - len(rest)])
    if isinstance(raw, Mapping):
        if not rest or rest[0] not in ("value", "unit", "source"):   # a {value, ...} mapping with a key missing or too many
            return head + f"{full} = {show(dict(raw))}: expected a number or {{value: ..., source: '...'}}"
        if rest[0] == "unit":
            return head + f"{full}.unit = {show(raw['unit'])}: the value is in {spec.unit!r}"
        if rest[0] == "source":
            return head + f"{full}.source = {show(raw['source'])}: expected a text saying where the value comes from"
        raw, rest = raw["value"], rest[1:]
    number = f"in {spec.unit}, allowed {spec.allowed()}"
    if spec.size > 1 and not rest:
        return head + f"{full} = {show(raw)}: expected a list of {spec.size} numbers in {spec.unit}, each in {spec.allowed()}"
    bad = _at(raw, rest)
    if problem.keyword == "type":
        return head + f"{full} = {show(raw)}: expected a number {number}"
    if problem.keyword == "finite" or (isinstance(bad, (int, float)) and not math.isfinite(bad)):
        return head + f"{full} = {show(raw)}: not a finite number; allowed {spec.allowed()} {spec.unit}"
    return head + f"{full} = {show(raw)}: outside the allowed range {spec.allowed()} {spec.unit}"


def parse_model_file(data, path: str, elements: Mapping[str, Sequence[str]]) -> ModelOverrides:
    """Check model-file data (a mapping as read from YAML) against the settable names (the schema
    :func:`model_file_schema`, through anklecore.schema); ``elements`` gives the known element
    names per group ("ligaments", "muscles")."""
    from anklecore import schema

    if data is None:
        data = {}
    schema.check(data, model_file_schema(elements), str(path),
                 message=lambda problem: _model_file_message(str(path), data, elements, problem))
    items = []
    subject = ""

    def add(key, raw):
        source = f"model file {path}"
        if isinstance(raw, Mapping):
            raw, source = raw["value"], str(raw.get("source") or source)
        value = tuple(float(x) for x in raw) if isinstance(raw, (list, tuple)) else float(raw)
        items.append((key, value, source))

    heads = _nested_heads()
    for key, raw in data.items():
        if key == "description":
            continue
        if key == "subject":  # a subject's geometry (anklerehab model import), checked when the model is built
            import json

            from geometry.subject import resolve_mesh_paths

            if not isinstance(raw, Mapping):
                raise DataFileError(f"model file {path}: subject = {raw!r}: expected the mapping "
                                    "'anklerehab model import' writes")
            subject = json.dumps(resolve_mesh_paths(raw, Path(path).parent), sort_keys=True)
            continue
        if key in GROUPS:
            for name, values in raw.items():
                for fname, fraw in values.items():
                    add(element_key(key, name, fname), fraw)
        elif key in heads:
            for sub, sraw in raw.items():
                add(f"{key}.{sub}", sraw)
        else:
            add(key, raw)
    return ModelOverrides(tuple(items), str(path), subject)


def read_model_file(path: str | Path, elements: Mapping[str, Sequence[str]]) -> ModelOverrides:
    path = Path(path)
    return parse_model_file(read_yaml(path, "model file"), str(path), elements)


__all__ = [
    "FieldSpec", "FIELDS", "LIGAMENT_FIELDS", "MUSCLE_FIELDS", "ENDPOINT_FIELDS", "LIGAMENT_FIXED_FIELDS",
    "MUSCLE_FIXED_FIELDS", "MODEL_FIELDS", "STATIC_FIELDS", "REST_LENGTH_FIELDS", "Parameter", "ParameterTable",
    "ModelOverrides", "element_key", "field_of", "closest", "parse_model_file", "read_model_file",
]
