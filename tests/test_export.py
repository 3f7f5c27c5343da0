"""Exports: OpenSim .mot/.sto (read back with OpenSim's own reader and an independent parser),
ROS 2 JointTrajectory YAML, CSV."""
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import yaml

from anklecore.errors import AnkleRehabError
from optimize import export as X
from plans import format as P
from test_optimize_standins import bowl_model, standin_platform


@pytest.fixture(scope="module")
def plan():
    T = 0.3
    knots = np.linspace(0, T, 7)
    tau = knots / T
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    end = np.array([0.3, -0.15])
    t, q, qd = P.resample(knots, np.outer(s, end), np.outer(sd, end), 0.003)
    return P.build_plan(t, q, qd, model=bowl_model(), platform=standin_platform(),
                        exercise={"type": "point_to_point", "method": "test"}, limits={}, weights={}, solver={})


def test_mot_independent_parser(plan, tmp_path):
    path = X.export_plan(plan, "mot", tmp_path / "plan.mot")
    header, cols, data = X.read_table(path)
    assert header["inDegrees"] == "yes" and int(header["nRows"]) == data.shape[0]
    assert cols == ["time", "ankle_angle_r", "subtalar_angle_r"]
    q = np.asarray(plan["trajectory"]["q_rad"])
    np.testing.assert_allclose(data[:, 1], -np.degrees(q[:, 0]), atol=1e-12)  # ankle_angle = -theta_a
    np.testing.assert_allclose(data[:, 2], np.degrees(q[:, 1]), atol=1e-12)


# OpenSim's wheel bundles its own casadi build; the two cannot be loaded into one process (each
# fails with undefined casadi symbols), so OpenSim reads the files in a child process.
_OSIM_READER = r"""
import json, sys
import opensim as osim
out = {}
for key, path in (("mot", sys.argv[1]), ("sto", sys.argv[2]), ("robot", sys.argv[3])):
    table = osim.TimeSeriesTable(path)
    out[key] = {
        "labels": list(table.getColumnLabels()),
        "time": list(table.getIndependentColumn()),
        "columns": {l: list(table.getDependentColumn(l).to_numpy()) for l in table.getColumnLabels()},
        "inDegrees": table.getTableMetaDataAsString("inDegrees"),
    }
st = osim.Storage(sys.argv[1])
out["storage"] = {"size": st.getSize(), "in_degrees": bool(st.isInDegrees())}
print(json.dumps(out))
"""


def _opensim_available():
    res = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True, text=True)
    return res.returncode == 0


def test_mot_and_sto_read_by_opensim(plan, tmp_path):
    if not _opensim_available():
        pytest.skip("opensim is not installed (pip install opensim); the independent parser tests still run")
    mot = X.export_plan(plan, "mot", tmp_path / "plan.mot")
    sto = X.export_plan(plan, "sto", tmp_path / "plan.sto")
    res = subprocess.run([sys.executable, "-c", _OSIM_READER, str(mot), str(sto), str(X.robot_sto_path(sto))],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout.strip().splitlines()[-1])
    t = np.asarray(plan["trajectory"]["time_s"])
    q = np.asarray(plan["trajectory"]["q_rad"])
    m = out["mot"]
    assert m["labels"] == ["ankle_angle_r", "subtalar_angle_r"] and m["inDegrees"] == "yes"
    np.testing.assert_allclose(m["time"], t, atol=1e-12)
    np.testing.assert_allclose(m["columns"]["subtalar_angle_r"], np.degrees(q[:, 1]), atol=1e-10)
    s = out["sto"]
    # the states file holds states only; the robot's columns are in a file of their own
    assert all(label.startswith("/jointset/") for label in s["labels"])
    assert "/robot/actuator_4/length" in out["robot"]["labels"]
    np.testing.assert_allclose(out["robot"]["time"], t, atol=1e-12)
    np.testing.assert_allclose(s["columns"]["/jointset/ankle_r/ankle_angle_r/value"], -q[:, 0], atol=1e-12)
    np.testing.assert_allclose(s["columns"]["/jointset/subtalar_r/subtalar_angle_r/speed"],
                               np.asarray(plan["trajectory"]["qdot_rad_s"])[:, 1], atol=1e-12)
    # Storage (the older reader of the OpenSim tools) reads the .mot too
    assert out["storage"] == {"size": t.size, "in_degrees": True}


def test_sto_independent_parser(plan, tmp_path):
    path = X.export_plan(plan, "sto", tmp_path / "plan.sto")
    header, cols, data = X.read_table(path)
    assert header["version"] == "3" and header["inDegrees"] == "no" and header["num_states"] == "4"
    assert header["OpenSimVersion"] == X.opensim_version()
    assert cols == ["time", "/jointset/ankle_r/ankle_angle_r/value", "/jointset/subtalar_r/subtalar_angle_r/value",
                    "/jointset/ankle_r/ankle_angle_r/speed", "/jointset/subtalar_r/subtalar_angle_r/speed"]
    header, cols, data = X.read_table(X.robot_sto_path(path))
    assert "num_states" not in header
    L = np.asarray(plan["trajectory"]["actuator_lengths_m"])
    np.testing.assert_allclose(data[:, cols.index("/robot/actuator_2/length")], L[:, 1], atol=1e-15)


def test_ros2_joint_trajectory(plan, tmp_path):
    msg = yaml.safe_load(X.export_plan(plan, "ros2", tmp_path / "plan.yaml").read_text())
    assert msg["joint_names"] == ["actuator_1", "actuator_2", "actuator_3", "actuator_4"]
    pts = msg["points"]
    assert len(pts) == len(plan["trajectory"]["time_s"])
    assert pts[1]["time_from_start"] == {"sec": 0, "nanosec": 3_000_000}
    last = plan["trajectory"]["time_s"][-1]
    assert pts[-1]["time_from_start"]["sec"] + pts[-1]["time_from_start"]["nanosec"] * 1e-9 == pytest.approx(last, abs=1e-9)
    assert all(len(p["positions"]) == 4 and len(p["velocities"]) == 4 for p in pts)
    # positions: the stroke from the plan's retracted length (tests/test_ros2.py: the URDF's zero)
    zero = plan["limits"]["actuator_length_range_m"][0]
    np.testing.assert_allclose(pts[7]["positions"], np.asarray(plan["trajectory"]["actuator_lengths_m"][7]) - zero)
    ankle = X.ros2_trajectory(plan, joints="ankle")
    assert ankle["joint_names"] == ["ankle_angle_r", "subtalar_angle_r"]


def test_csv(plan, tmp_path):
    df = pd.read_csv(X.export_plan(plan, "csv", tmp_path / "plan.csv"))
    assert len(df) == len(plan["trajectory"]["time_s"])
    np.testing.assert_allclose(df["actuator_3_velocity_m_s"], np.asarray(plan["trajectory"]["actuator_velocities_m_s"])[:, 2])


def test_unknown_format_writes_nothing(plan, tmp_path):
    with pytest.raises(AnkleRehabError, match="allowed: mot, sto, ros2, csv"):
        X.export_plan(plan, "bvh", tmp_path / "x.bvh")
    assert list(tmp_path.iterdir()) == []
