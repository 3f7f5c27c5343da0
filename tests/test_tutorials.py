"""The tutorial scripts of examples/tutorials/ (shown in the docs) run as a user runs them and
produce what their pages say: plans whose optimum beats the initial path, a sensitivity study whose
numbers are the model's, exports that hold the plan, and an execution that follows it."""
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

TUTORIALS = Path(__file__).resolve().parents[1] / "examples" / "tutorials"


def run_tutorial(name: str, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(TUTORIALS / name), str(out)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    assert "Traceback" not in proc.stderr
    return out


@pytest.mark.slow
def test_plan_an_exercise(tmp_path):
    from plans.format import load_plan

    out = run_tutorial("plan_an_exercise.py", tmp_path)
    summary = json.loads((out / "summary.json").read_text())
    for method in ("spline", "collocation"):
        s = summary[method]
        assert s["success"], s["status"]
        assert 0 < s["cost_final"] < s["cost_initial"], (method, s["cost_initial"], s["cost_final"])

    spline = load_plan(out / "spline_plan.json")        # schema, hashes, kinematic consistency
    q = np.asarray(spline["trajectory"]["q_rad"])
    qd = np.asarray(spline["trajectory"]["qdot_rad_s"])
    np.testing.assert_allclose(q[0], [0, 0], atol=1e-9)
    np.testing.assert_allclose(q[-1], np.radians([20, 10]), atol=1e-6)   # both end coordinates fixed
    np.testing.assert_allclose(qd[[0, -1]], 0, atol=1e-9)                  # rest to rest
    dt = np.diff(spline["trajectory"]["time_s"])
    np.testing.assert_allclose(dt, spline["control_period_s"], rtol=1e-9)
    for suffix in ("path", "cost", "loads"):
        assert (out / f"spline_plan_{suffix}.png").stat().st_size > 1000

    cycle = load_plan(out / "cycle_plan.json")
    q = np.degrees(cycle["trajectory"]["q_rad"])
    qd = np.asarray(cycle["trajectory"]["qdot_rad_s"])
    assert cycle["exercise"]["type"] == "dorsi_plantar"
    np.testing.assert_allclose(q[[0, -1]], 0, atol=1e-6)                   # from rest at neutral ...
    np.testing.assert_allclose(qd[[0, -1]], 0, atol=1e-9)                  # ... back to rest there
    assert q[:, 0].max() == pytest.approx(10, abs=0.2) and q[:, 0].min() == pytest.approx(-10, abs=0.2)
    assert cycle["trajectory"]["time_s"][-1] == pytest.approx(4.0, abs=cycle["control_period_s"])


def test_sensitivity_study(tmp_path, model):
    from optimize.sensitivity import WRENCH_NAMES, THESIS_POSES_DEG

    out = run_tutorial("sensitivity_study.py", tmp_path)
    result = json.loads((out / "sensitivity.json").read_text())
    names = result["parameters"]
    assert names and set(names) <= set(model.param_names)

    # the nominal wrench is the model's own holding wrench w* at the thesis poses
    for i, pose in enumerate(np.radians(THESIS_POSES_DEG)):
        w_star = np.asarray(model.f_static(pose, model.p_nominal)[3]).ravel()
        for k, name in enumerate(WRENCH_NAMES):
            assert result["nominal_wrench"][name][i] == pytest.approx(w_star[k], rel=1e-9, abs=1e-12)

    with open(out / "monte_carlo_summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(THESIS_POSES_DEG) * len(WRENCH_NAMES)
    for r in rows:
        lo, p25, med, p975, hi = (float(r[k]) for k in ("min", "p2.5", "median", "p97.5", "max"))
        assert lo <= p25 <= med <= p975 <= hi and lo <= float(r["nominal"]) <= hi

    with open(out / "top_parameters.csv") as fh:
        top = list(csv.DictReader(fh))
    assert {r["parameter"] for r in top} <= set(names)
    assert len(top) == 3 * len(THESIS_POSES_DEG) * len(WRENCH_NAMES)
    assert (out / "table_6_2.md").read_text().startswith("|")

    # the exact gradients predict the Monte Carlo spread to first order: the exponential laws
    # make the response convex (the sampled spread is larger), but not by more than a factor 2
    for c in result["spread_check"]:
        assert c["std_monte_carlo"] > 0
        assert 0.5 < c["std_first_order"] / c["std_monte_carlo"] < 2.0, c


@pytest.mark.slow
def test_export_and_execute(tmp_path):
    from optimize.export import read_table
    from plans.format import load_plan

    out = run_tutorial("export_and_execute.py", tmp_path)
    plan = load_plan(out / "plan.json")
    tr = plan["trajectory"]
    q = np.asarray(tr["q_rad"])
    n = len(tr["time_s"])
    np.testing.assert_allclose(q[-1], np.radians([12, 4]), atol=1e-6)

    # exports: the same trajectory in each file
    with open(out / "plan.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n
    np.testing.assert_allclose([[float(r["theta_a_rad"]), float(r["theta_s_rad"])] for r in rows], q, rtol=0, atol=1e-12)
    _, cols, table = read_table(out / "plan.sto")
    assert table.shape[0] == n
    ankle = next(i for i, c in enumerate(cols) if c.endswith("ankle_angle_r/value"))
    subtalar = next(i for i, c in enumerate(cols) if c.endswith("subtalar_angle_r/value"))
    np.testing.assert_allclose(table[:, ankle], -q[:, 0], atol=1e-12)     # OpenSim: dorsiflexion +
    np.testing.assert_allclose(table[:, subtalar], q[:, 1], atol=1e-12)
    ros2 = yaml.safe_load((out / "plan_ros2.yaml").read_text())
    assert ros2["joint_names"] == plan["actuator_names"] and len(ros2["points"]) == n
    zero = plan["limits"]["actuator_length_range_m"][0]     # positions: stroke from the retracted length
    np.testing.assert_allclose([p["positions"] for p in ros2["points"]], np.asarray(tr["actuator_lengths_m"]) - zero,
                               atol=1e-12)

    # the execution: completed without a safety event, and the robot followed the plan
    summary = json.loads((out / "execution" / "summary.json").read_text())
    assert summary["completed"] and not summary["stopped"] and summary["safety_events"] == []
    log = np.load(out / "execution" / "log.npz")
    theta_d, theta = log["theta_d"], log["theta"]
    np.testing.assert_allclose(theta_d, tr["platform_euler_xyz_rad"], atol=1e-12)   # the plan was the reference
    err = np.degrees(np.abs(theta - theta_d))
    assert err.max() < 3.5, err.max(axis=0)            # deg; the relaxed foot's loads vs 10 N m/rad impedance
    assert err[-1].max() < 2.0, err[-1]
    # it moved: the plantarflexion reached is most of the plan's 12.4 deg
    assert math.degrees(theta[-1, 0]) > 0.8 * math.degrees(theta_d[-1, 0])
    tracking = json.loads((out / "tracking.json").read_text())
    np.testing.assert_allclose(tracking["max_error_deg"], err.max(axis=0), rtol=1e-9)
    for png in summary["plots"]:
        assert (out / "execution" / png).stat().st_size > 1000
