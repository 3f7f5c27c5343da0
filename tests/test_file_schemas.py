"""Model files and platform files are checked by a JSON schema (anklecore.schema, jsonschema) that
is generated from their field tables (biomech.parameters.FIELDS, robot_interface.platform.
PLATFORM_ENTRIES): one definition of every name, unit and range, with the messages (file, field,
value, range, "did you mean") in each file's words (issue 15, part 2)."""
from __future__ import annotations

import copy
import math

import jsonschema
import pytest
import yaml

from anklecore.errors import DataFileError
from biomech.parameters import FIELDS, GROUPS, model_file_schema, parse_model_file
from robot_interface.platform import (
    DEFAULT_PLATFORM_FILE,
    PLATFORM_ENTRIES,
    load_platform,
    platform_file_schema,
)

ELEMENTS = {"ligaments": ("CFL", "ATaFL"), "muscles": ("SOL",)}


def _model_doc(name: str, value):
    group = next((g for g in GROUPS if name in FIELDS[g]), None)
    if group is not None:
        return {group: {ELEMENTS[group][0]: {name: value}}}
    if "." in name:
        head, sub = name.split(".", 1)
        return {head: {sub: value}}
    return {name: value}


def _model_cases():
    """(field, value, accepted by the table) at and just past each field's bounds."""
    for group, fields in FIELDS.items():
        for name, spec in fields.items():
            span = spec.high - spec.low
            for v, ok in ((spec.low, spec.low_inclusive), (spec.high, True), (spec.high + 1e-3 * span, False),
                          (spec.low - 1e-3 * span, False), (0.5 * (spec.low + spec.high), True)):
                yield name, ([v] * spec.size if spec.size > 1 else v), ok


@pytest.fixture(scope="module")
def model_validator():
    schema = model_file_schema(ELEMENTS)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("name, value, ok", list(_model_cases()))
def test_model_file_schema_is_the_field_table(model_validator, name, value, ok):
    """The generated schema and the loader accept exactly the table's range, and the loader's
    refusal names the field, the value, the table's range and unit."""
    doc = _model_doc(name, value)
    assert model_validator.is_valid(doc) == ok
    spec = next(f for g in FIELDS.values() for n, f in g.items() if n == name)
    if ok:
        items = parse_model_file(doc, "m.yaml", ELEMENTS).items
        assert len(items) == 1 and items[0][0].endswith(name.split(".")[-1]) and items[0][2] == "model file m.yaml"
    else:
        with pytest.raises(DataFileError) as exc:
            parse_model_file(doc, "m.yaml", ELEMENTS)
        msg = str(exc.value)
        assert msg.startswith("model file m.yaml: ") and name.split(".")[-1] in msg
        assert f"outside the allowed range {spec.allowed()} {spec.unit}" in msg


def test_model_file_value_with_source_and_unit():
    doc = {"ligaments": {"CFL": {"A_N": {"value": 12.0, "source": "my fit", "unit": "N"}}},
           "ligament_relaxation_reference_strain": {"value": 0.1, "unit": 1}}   # YAML reads `unit: 1` as 1
    items = dict((k, (v, s)) for k, v, s in parse_model_file(doc, "m.yaml", ELEMENTS).items)
    assert items["ligaments.CFL.A_N"] == (12.0, "my fit")
    assert items["ligament_relaxation_reference_strain"][0] == 0.1
    for bad, words in (({"knee_deg": {"value": 30, "source": 5}}, "knee_deg.source = 5: expected a text"),
                       ({"knee_deg": {"value": 30, "typo": 1}}, "expected a number or {value: ..., source: '...'}"),
                       ({"muscles": {"SOL": {"F_max_Nx": 1}}}, "did you mean 'F_max_N'"),
                       ({"description": [float("nan")]}, "description = nan: not a finite number")):
        with pytest.raises(DataFileError) as exc:
            parse_model_file(bad, "m.yaml", ELEMENTS)
        assert words in str(exc.value), str(exc.value)


def _platform_doc():
    return yaml.safe_load(DEFAULT_PLATFORM_FILE.read_text())


def test_platform_schema_is_the_entry_table():
    schema = platform_file_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid(_platform_doc())
    for section, entries in PLATFORM_ENTRIES.items():
        props = schema["properties"][section]["properties"]
        assert set(props) - {"layout"} == set(entries)
        for key, entry in entries.items():
            if entry.angle:   # the bounds in each unit the file may use
                for branch in props[key]["allOf"]:
                    unit = branch["if"]["properties"]["unit"]["const"]
                    value = branch["then"]["properties"]["value"]
                    while value.get("type") == "array":
                        value = value["items"]
                    scale = math.pi / 180 if unit == "deg" else 1.0
                    if entry.high is not None:
                        assert value["maximum"] * scale == pytest.approx(entry.high)
            elif entry.low is not None and not entry.shape:
                assert props[key]["properties"]["value"]["minimum"] == entry.low


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["limits"].update(forse_max=d["limits"].pop("force_max")),
     "limits.forse_max: unknown entry (did you mean 'force_max'?)"),
    (lambda d: d.update(geometri=d.pop("geometry")), "geometri: unknown section (did you mean 'geometry'?)"),
    (lambda d: d["limits"]["ujoint_max"].update(value=100.0), "limits.ujoint_max = 100.0 is outside the allowed range [0, 90] deg"),
    (lambda d: d["limits"]["ujoint_max"].update(value=2.0, unit="rad"), "[0, 1.5708] rad"),
    (lambda d: d["geometry"]["theta0"].update(value=-400.0), "geometry.theta0 = -400.0 is outside the allowed range [-360, 360] deg"),
    (lambda d: d["geometry"].pop("layout"), "geometry.layout = None: allowed 'polar' or 'points'"),
    (lambda d: d["geometry"].pop("r1"), "geometry.r1: missing"),
    (lambda d: d["geometry"]["n_links"].update(value=3.5), "geometry.n_links: expected an integer, got 3.5"),
    (lambda d: d["analysis"]["passive_joint_limits"].update(value="maybe"), "expected true or false, got 'maybe'"),
    (lambda d: d["limits"]["stroke"].update(value=float("nan")), "limits.stroke: value nan must be finite"),
    (lambda d: d["geometry"].update(layout="points"), "geometry.base_points_m: missing"),
    (lambda d: d.pop("analysis"), "section 'analysis' is missing or not a mapping"),
])
def test_platform_file_messages(tmp_path, mutate, words):
    doc = copy.deepcopy(_platform_doc())
    mutate(doc)
    path = tmp_path / "platform.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(DataFileError) as exc:
        load_platform(path)
    assert str(exc.value).startswith(f"{path}: ") and words in str(exc.value), str(exc.value)


def test_platform_numbers_written_as_text_and_in_radians_load(tmp_path):
    """PyYAML (YAML 1.1) reads 1.0e3 as text: still a number; an angle in rad gives the same platform."""
    doc = _platform_doc()
    doc["limits"]["force_max"]["value"] = "2.0e3"
    doc["limits"]["ujoint_max"] = {"value": math.radians(35.0), "unit": "rad", "source": "test"}
    path = tmp_path / "platform.yaml"
    path.write_text(yaml.safe_dump(doc))
    data = load_platform(path)
    reference = load_platform(DEFAULT_PLATFORM_FILE)
    assert data.geometry.force_max == 2000.0
    assert data.geometry.ujoint_max == pytest.approx(reference.geometry.ujoint_max, abs=1e-15)
    assert data.analysis == reference.analysis and data.dynamics.ee_mass == reference.dynamics.ee_mass


def test_every_schema_the_loaders_use_is_a_valid_json_schema():
    """The loaders build their validators without re-checking the schema (it cost ~0.3 s of every
    command's start): every schema of the package is checked against the metaschema here."""
    from biomech.model import build_default_model
    from geometry.attachments import ATTACHMENTS_SCHEMA
    from optimize.collocation import LIMITS_SCHEMA
    from optimize.spline_problem import WEIGHTS_SCHEMA
    from plans.format import PLAN_SCHEMA

    model = build_default_model()
    elements = {"ligaments": tuple(model.ligament_names), "muscles": tuple(model.muscle_names)}
    schemas = [platform_file_schema(), model_file_schema(elements), model_file_schema(ELEMENTS), ATTACHMENTS_SCHEMA,
               LIMITS_SCHEMA, WEIGHTS_SCHEMA, PLAN_SCHEMA]
    for s in schemas:
        jsonschema.Draft202012Validator.check_schema(s)
    broken = dict(platform_file_schema(), type="mapping")   # the check can fail: "mapping" is not a JSON type
    with pytest.raises(jsonschema.exceptions.SchemaError):
        jsonschema.Draft202012Validator.check_schema(broken)
