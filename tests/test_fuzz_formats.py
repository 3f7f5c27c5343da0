"""Property-based fuzzing of the file loaders (issue 15): a mutated plan, attachment, limits,
weights, model or platform file is either loaded or refused with one of the package's errors
(an ``AnkleRehabError`` naming the file), never another exception. The mutations are those of
bench/fuzz.py (``make fuzz`` runs >= 100 000 of them); here hypothesis drives a bounded,
derandomised number per format so CI is reproducible."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from anklecore.errors import AnkleRehabError, DataFileError
from bench import fuzz as F
from test_optimize_standins import standin_platform

CI = settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


class HypothesisChooser:
    def __init__(self, data):
        self.data = data

    def index(self, n: int) -> int:
        return self.data.draw(st.integers(0, n - 1)) if n > 1 else 0


@pytest.fixture(scope="module")
def formats():
    from biomech.model import build_default_model

    model = build_default_model()
    return F.formats(model, plan=F.sample_plan(model, standin_platform()))


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _case(fmt, data, path):
    exc = F.one_case(fmt, HypothesisChooser(data), path)
    if exc is not None:
        raise AssertionError(f"{fmt.name} loader crashed with {type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize("name", ["plan", "attachments", "limits", "weights", "model", "platform"])
def test_valid_sample_loads(formats, workdir, name):
    fmt = formats[name]
    path = workdir / f"valid.{fmt.writer}"
    path.write_bytes(fmt.encode(fmt.doc))
    assert fmt.loader(path) is not None


@CI
@given(data=st.data())
def test_plan_loader_never_crashes(formats, workdir, data):
    _case(formats["plan"], data, workdir / "p.json")


@CI
@given(data=st.data())
def test_attachments_loader_never_crashes(formats, workdir, data):
    _case(formats["attachments"], data, workdir / "a.yaml")


@settings(CI, max_examples=120)
@given(data=st.data())
def test_limits_loader_never_crashes(formats, workdir, data):
    _case(formats["limits"], data, workdir / "l.yaml")


@settings(CI, max_examples=120)
@given(data=st.data())
def test_weights_loader_never_crashes(formats, workdir, data):
    _case(formats["weights"], data, workdir / "w.yaml")


@CI
@given(data=st.data())
def test_model_file_loader_never_crashes(formats, workdir, data):
    _case(formats["model"], data, workdir / "m.yaml")


@CI
@given(data=st.data())
def test_platform_loader_never_crashes(formats, workdir, data):
    _case(formats["platform"], data, workdir / "f.yaml")


# the values that crashed the loaders before issue 15 (the fuzz campaign's findings), each refused
# with a message naming the file and the field
@pytest.mark.parametrize("name, mutate, field", [
    ("limits", lambda d: d.update(velocity_max_deg_s=10**400), "velocity_max_deg_s"),
    ("limits", lambda d: d.update(range_deg={"ankle": [-20, 10**400]}), "range_deg/ankle/1"),
    ("limits", lambda d: d.update(jerk_max_deg_s3="fast"), "jerk_max_deg_s3"),
    ("weights", lambda d: d.update(CFL=float("nan")), "CFL"),
    ("weights", lambda d: d.update(CFL=[1, 2]), "CFL"),
    ("model", lambda d: d["ligaments"]["CFL"].update(A_N=10**400), "ligaments.CFL.A_N"),
    ("platform", lambda d: d["geometry"]["r1"].update(value=[0.1, 0.2]), "geometry.r1"),
    ("platform", lambda d: d["geometry"]["r1"].update(value=10**400), "geometry.r1"),
    ("attachments", lambda d: d["ligaments"][0]["params"]["A_N"].update(value=10**400), "params.A_N.value"),
    ("attachments", lambda d: d["ligaments"][0]["points"][0].update(position_m=[[0.0], 0.0, 0.0]), "position_m"),
    ("attachments", lambda d: d["ligaments"][1].update(params=[1, 2]), "params"),
])
def test_former_crashes_are_named_errors(formats, workdir, name, mutate, field):
    import copy

    fmt = formats[name]
    doc = copy.deepcopy(fmt.doc)
    mutate(doc)
    path = workdir / f"bad-{name}.{fmt.writer}"
    path.write_bytes(fmt.encode(doc))
    with pytest.raises(AnkleRehabError) as exc:
        fmt.loader(path)
    message = str(exc.value)
    assert str(path) in message and field.split("/")[0].split(".")[-1] in message and "\n" not in message


def test_deep_nesting_and_non_utf8_are_data_file_errors(formats, workdir):
    for name in ("plan", "attachments", "limits", "weights", "model", "platform"):
        fmt = formats[name]
        for body in (b"[" * 100000 + b"]" * 100000, b"a:\n  b: \xff\xfe\n"):
            path = workdir / f"odd-{name}.{fmt.writer}"
            path.write_bytes(body)
            with pytest.raises(DataFileError, match="nested too deeply|not UTF-8|corrupt|expected|JSON") as exc:
                fmt.loader(path)
            assert str(path) in str(exc.value)


def test_limits_schema_names_the_allowed_range(formats, workdir):
    path = workdir / "neg.yaml"
    path.write_text("velocity_max_deg_s: -5\n")
    with pytest.raises(DataFileError, match=r"field 'velocity_max_deg_s' = -5: outside the allowed range \(0, inf\) deg/s"):
        formats["limits"].loader(path)
    path.write_text("range_deg: {ankle: [-20, 400]}\n")
    with pytest.raises(DataFileError, match=r"range_deg/ankle/1' = 400: outside the allowed range \[-180, 180\] deg"):
        formats["limits"].loader(path)


def test_errors_at_a_key_and_an_index_of_the_same_place_do_not_crash_the_ranking():
    """Found by `make fuzz` (limits file, seed 7, case 38048): jsonschema's best_match compared a str
    with an int path entry (TypeError); anklecore.schema ranks such errors with the paths as text."""
    import jsonschema

    from anklecore import schema

    as_list = jsonschema.Draft202012Validator({"properties": {"a": {"items": {"type": "number"}}}})
    as_map = jsonschema.Draft202012Validator({"properties": {"a": {"additionalProperties": {"type": "number"}}}})
    errors = list(as_list.iter_errors({"a": ["x"]})) + list(as_map.iter_errors({"a": {"k": "x"}}))
    assert [list(e.path) for e in errors] == [["a", 0], ["a", "k"]]
    with pytest.raises(TypeError):
        jsonschema.exceptions.best_match(iter(errors))
    assert schema.best_error(errors) in errors


def test_an_impedance_too_large_for_its_eigenvalues_is_refused_not_crashed():
    """Found by `make fuzz` (plan file, seed 7, case 1459): entries near the float range made
    eigvalsh fail (LinAlgError); such a matrix is refused by its size."""
    from plans.format import impedance_problem

    huge = np.diag([1e308, 1e308, 1e308])
    huge[0, 1] = huge[1, 0] = 1.7e308
    problem = impedance_problem(huge, np.eye(3))
    assert problem is not None and problem.startswith("stiffness") and "far above" in problem
    assert impedance_problem(100.0 * np.eye(3), np.eye(3)) is None
