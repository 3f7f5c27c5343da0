"""Exercise plans: building, schema, version, hash and consistency checks."""
import json

import numpy as np
import pytest

from anklecore.errors import AnkleRehabError, DataFileError
from plans import format as P
from test_optimize_standins import bowl_model, standin_platform


def _trajectory(T=0.5, end=(0.3, 0.2), period=P.DEFAULT_CONTROL_PERIOD_S):
    knots = np.linspace(0, T, 11)
    tau = knots / T
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    end = np.asarray(end)
    return P.resample(knots, np.outer(s, end), np.outer(sd, end), period)


@pytest.fixture(scope="module")
def model():
    return bowl_model()


@pytest.fixture(scope="module")
def platform():
    return standin_platform()


@pytest.fixture(scope="module")
def plan(model, platform):
    t, q, qd = _trajectory()
    return P.build_plan(t, q, qd, model=model, platform=platform,
                        exercise={"type": "point_to_point", "method": "test"},
                        limits={"velocity_max_rad_s": 2.0}, weights={"ATaFL": 1e-5},
                        solver={"iterations": 3, "return_status": "Solve_Succeeded"},
                        impedance=P.impedance_schedule([0, 0.25, 0.5], stiffness=[10.0, 20.0]))


def test_plan_contents_units_and_round_trip(plan, platform, tmp_path):
    tr = plan["trajectory"]
    t = np.asarray(tr["time_s"])
    assert t[0] == 0 and 0.5 <= t[-1] < 0.5 + 0.003  # stretched to whole periods
    np.testing.assert_allclose(np.diff(t), 0.003, atol=1e-12)
    # foot Euler angles of Rx(θa) Ry(θs) are exactly (θa, θs, 0)
    np.testing.assert_allclose(np.asarray(tr["foot_euler_xyz_rad"])[:, :2], tr["q_rad"], atol=1e-12)
    L = np.asarray(tr["actuator_lengths_m"])
    assert L.shape == (t.size, 4)
    np.testing.assert_allclose(L[0], platform.lengths(np.zeros(3)), atol=1e-12)
    # velocities are the derivative of the lengths
    Ld = np.asarray(tr["actuator_velocities_m_s"])
    np.testing.assert_allclose(np.gradient(L, t, axis=0)[5:-5], Ld[5:-5], atol=1e-4)
    assert plan["units"]["actuator_lengths_m"] == "m"
    assert plan["impedance_schedule"][1]["stiffness_Nm_per_rad"][0][0] == 20.0
    assert plan["provenance"]["weights"] == {"ATaFL": 1e-5}
    assert len(plan["provenance"]["model_data_sha256"]) == 64
    path = P.save_plan(plan, tmp_path / "plan.json")
    back = P.load_plan(path, platform=platform)
    assert back == json.loads(json.dumps(plan))


def _write(tmp_path, data, name="p.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def test_truncated_plan_is_refused(plan, tmp_path):
    path = P.save_plan(plan, tmp_path / "plan.json")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(DataFileError, match="truncated"):
        P.load_plan(path)


def test_newer_version_is_refused(plan, tmp_path):
    data = P.rehash(json.loads(json.dumps(plan)) | {"version": P.PLAN_VERSION + 1})
    with pytest.raises(DataFileError, match="newer"):
        P.load_plan(_write(tmp_path, data))


def test_edited_plan_is_refused(plan, tmp_path):
    data = json.loads(json.dumps(plan))
    data["trajectory"]["q_rad"][10][0] += 0.01
    with pytest.raises(DataFileError, match="edited after"):
        P.load_plan(_write(tmp_path, data))


def test_schema_violation_names_the_field(plan, tmp_path):
    data = json.loads(json.dumps(plan))
    data["trajectory"]["q_rad"][3] = [0.1]
    P.rehash(data)
    with pytest.raises(DataFileError, match="trajectory/q_rad/3"):
        P.load_plan(_write(tmp_path, data))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["trajectory"]["time_s"].__setitem__(5, d["trajectory"]["time_s"][4]), "increase strictly"),
    (lambda d: d["trajectory"]["time_s"].pop(), "rows"),
    (lambda d: d["limits"].__setitem__("q_upper_rad", [0.1, 0.1]), "outside the planned range"),
    (lambda d: [r.__setitem__(0, r[0] * 2) for r in d["trajectory"]["qdot_rad_s"]], "time derivative"),
    (lambda d: d["limits"].__setitem__("actuator_length_range_m", [0.40, 0.41]), "stroke"),
])
def test_inconsistent_plans_are_refused_even_with_a_valid_hash(plan, tmp_path, edit, message):
    data = json.loads(json.dumps(plan))
    edit(data)
    P.rehash(data)
    with pytest.raises(DataFileError, match=message):
        P.load_plan(_write(tmp_path, data))


def test_lengths_not_matching_ik_are_refused(plan, tmp_path):
    path = P.save_plan(plan, tmp_path / "plan.json")
    with pytest.raises(DataFileError, match="inverse kinematics"):
        P.load_plan(path, platform=standin_platform(offset=1e-4))


def test_save_refuses_a_plan_whose_hash_is_stale(plan, tmp_path):
    data = json.loads(json.dumps(plan))
    data["exercise"]["type"] = "other"
    with pytest.raises(AnkleRehabError, match="hash"):
        P.save_plan(data, tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_build_refuses_a_trajectory_outside_the_stroke(model):
    t, q, qd = _trajectory(end=(0.0, 0.6))  # 34 deg of inversion: past the actuator stroke
    with pytest.raises(DataFileError, match="stroke"):
        P.build_plan(t, q, qd, model=model, platform=standin_platform(), exercise={"type": "x", "method": "y"},
                     limits={}, weights={}, solver={})


def test_cubic_hermite_is_scipys_and_interpolates_its_knots():
    """plans.format.cubic_hermite (resample's interpolant, numpy only) against scipy's
    CubicHermiteSpline on uneven knots: values and slopes, inside, at and between the knots."""
    from scipy.interpolate import CubicHermiteSpline

    rng = np.random.default_rng(3)
    t_knots = np.cumsum(rng.uniform(0.05, 0.3, 12))
    y, dy = rng.normal(size=(12, 2)), rng.normal(size=(12, 2))
    t = np.concatenate([np.linspace(t_knots[0], t_knots[-1], 501), t_knots])
    value, slope = P.cubic_hermite(t_knots, y, dy, t)
    ref = CubicHermiteSpline(t_knots, y, dy, axis=0)
    assert np.allclose(value, ref(t), rtol=0, atol=1e-12)
    assert np.allclose(slope, ref(t, 1), rtol=0, atol=1e-10)
    assert np.allclose(value[-12:], y, atol=1e-13) and np.allclose(slope[-12:], dy, atol=1e-11)
