"""End to end on the REAL simulated robot: ``anklerehab plan`` -> plan.json -> execute with the
impedance controller in passive mode on the coupled Exudyn foot + platform plant (behind the robot's
0.75 ms MIMO force loop), and a sensor dropout on the same plant giving a logged safe stop.

The plant's step() restarts the solver every 0.75 ms, so the plan is short (1 s, 6 deg / 3 deg)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from anklerehab.cli import main
from robot_interface.cli_execute import make_simulated_robot, run_execute
from robot_interface.driver import FaultInjectingDriver, FaultSpec


@pytest.fixture(scope="module")
def model():
    from biomech.model import build_default_model
    return build_default_model()


@pytest.fixture(scope="module")
def plan_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    main(["plan", "--from", "0,0", "--to", "6,3", "--duration", "1.0", "--out", str(path)])
    return path


class Recorder:
    """robot_factory for run_execute that keeps the driver, so the test can read the TRUE plant."""

    def __init__(self, faults=None):
        self.faults, self.driver = faults, None

    def __call__(self, platform, dynamics, plan, model, **kw):
        self.driver = make_simulated_robot(platform, dynamics, plan, model, **kw)
        return FaultInjectingDriver(self.driver, self.faults) if self.faults is not None else self.driver


def check_true_plant_within_limits(rec, log):
    loop = rec.driver.plant.plant             # InnerForceLoopPlant (inside the patient)
    plant = loop.plant                        # CoupledPlant
    assert loop.plant_events == [] and plant.safety_events == []    # no stroke, force or solver stop
    g = plant.platform_data.geometry
    assert np.all(log["lengths"] > g.length_min) and np.all(log["lengths"] < g.length_max)
    assert np.max(np.abs(log["F_meas"])) < g.force_max
    assert np.max(np.abs(log["F_cmd"])) <= g.force_max
    assert np.all(np.isfinite(log["theta_true"])) and np.all(np.isfinite(log["ligament_tension_true"]))


def test_passive_impedance_plan_runs_on_the_coupled_plant(plan_path, model, tmp_path):
    rec = Recorder()
    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=rec)
    assert s["completed"] and not s["stopped"] and s["safety_events"] == []
    plan = json.loads(plan_path.read_text())
    n = len(plan["trajectory"]["time_s"])
    assert s["samples"] == n
    log = dict(np.load(tmp_path / "log.npz"))
    check_true_plant_within_limits(rec, log)
    # tracking of the TRUE platform orientation (the plan moves 6 deg in x): a few degrees at most,
    # and the robot's own estimate (FK of the lengths) agrees with the truth
    for ax in "xyz":
        assert s["rms_error_deg"][ax] < 2.5, s["rms_error_deg"]
        assert s["rms_error_true_deg"][ax] < 2.5, s["rms_error_true_deg"]
        assert s["max_estimation_error_deg"][ax] < 1.0, s["max_estimation_error_deg"]
    th_d, th = log["theta_d"], log["theta_true"]
    assert abs(math.degrees(th[-1, 0] - th_d[-1, 0])) < 1.5          # arrived at the target
    assert math.degrees(th[-1, 0]) > 4.0                              # and actually moved there
    # the null-space regulation holds the -150 N vertical force once the start-up transient is over
    settled = log["t"] > 0.6
    assert abs(np.mean(log["f_vert"][settled]) + 150.0) < 10.0
    assert 0 < s["peak_actuator_force_N"] < 500.0
    assert s["peak_ligament_tension_N"] > 0 and s["peak_ligament_tension_true_N"] > 0
    for f in s["plots"]:
        assert (tmp_path / f).stat().st_size > 10_000


def test_sensor_dropout_is_a_logged_safe_stop_on_the_coupled_plant(plan_path, model, tmp_path):
    rec = Recorder(FaultSpec(dropout=(0.15, 10.0)))
    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=rec)
    assert s["stopped"] and not s["completed"]
    ev = s["safety_events"][0]
    assert ev["kind"] == "timeout" and "watchdog" in ev["reason"]
    assert 0.15 + 0.05 - 0.004 <= ev["time"] <= 0.15 + 0.05 + 0.01
    log = dict(np.load(tmp_path / "log.npz"))
    check_true_plant_within_limits(rec, log)
    stop = np.flatnonzero(log["stopping"])
    assert stop.size * 0.003 >= 0.5 + 0.3 - 0.01                     # ramp + hold run and logged
    # a ramp to the holding force, never a drop: commands rate limited, the hold still carries the foot
    assert np.max(np.abs(np.diff(log["F_cmd"], axis=0))) <= 20000.0 * 0.003 + 1e-9
    assert np.linalg.norm(log["F_cmd"][-1]) > 50.0
    # the true foot did not fall: within a few degrees of where the stop began
    drift = np.degrees(np.abs(log["theta_true"][-1] - log["theta_true"][stop[0]]))
    assert np.all(drift < 5.0), drift
    assert json.loads((tmp_path / "summary.json").read_text())["safety_events"][0]["kind"] == "timeout"
