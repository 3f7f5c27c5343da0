"""End to end on the REAL simulated robot: ``anklerehab plan`` -> plan.json -> execute with the
impedance controller in passive mode on the coupled Exudyn foot + platform plant (behind the robot's
0.75 ms MIMO force loop), and a sensor dropout on the same plant giving a logged safe stop.

The other faults of the issue on the same plant: a stuck length sensor, ten times the sensor noise,
actuator saturation, 20 ms of latency, a 30 N m spasm against the motion (the simulated patient's
involuntary moment) and a plan outside the envelope. The plan is short (1 s, 6 deg / 3 deg)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from anklerehab.commands.execute import make_simulated_robot, run_execute
from robot_interface.driver import FaultInjectingDriver, FaultSpec


@pytest.fixture(scope="module")
def plan_path(cli_plan):
    return cli_plan("6,3")


class Recorder:
    """robot_factory for run_execute that keeps the driver, so the test can read the TRUE plant."""

    def __init__(self, faults=None, **extra):
        self.faults, self.driver, self.extra = faults, None, extra

    def __call__(self, platform, dynamics, plan, model, **kw):
        self.driver = make_simulated_robot(platform, dynamics, plan, model, **{**kw, **self.extra})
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
    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=rec, allow_unsigned=True)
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
    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=rec, allow_unsigned=True)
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


def run_fault(plan_path, model, tmp_path, faults=None, **extra):
    rec = Recorder(faults if faults is not None else FaultSpec(), **extra)
    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=rec, allow_unsigned=True)
    log = dict(np.load(tmp_path / "log.npz"))
    check_true_plant_within_limits(rec, log)
    # never a jump in the command; events carry time, kind and reason
    assert np.max(np.abs(np.diff(log["F_cmd"], axis=0))) <= 20000.0 * 0.003 + 1e-9
    for ev in s["safety_events"]:
        assert set(ev) == {"time", "kind", "reason"} and ev["reason"]
    return s, log


def assert_safe_stop(s, log, kinds):
    assert s["stopped"] and not s["completed"]
    assert s["safety_events"][0]["kind"] in kinds, s["safety_events"]
    stop = np.flatnonzero(log["stopping"])
    assert stop.size * 0.003 >= 0.5 + 0.3 - 0.01                     # ramp + hold run and logged
    assert np.linalg.norm(log["F_cmd"][-1]) > 50.0                   # the hold still carries the foot


def test_stuck_length_sensor_on_the_coupled_plant(plan_path, model, tmp_path):
    s, log = run_fault(plan_path, model, tmp_path, FaultSpec(stuck=(0.3, "lengths", 2)))
    assert_safe_stop(s, log, {"stuck"})
    assert "actuator 3" in s["safety_events"][0]["reason"] and s["safety_events"][0]["time"] > 0.3


def test_ten_times_the_noise_is_survived_on_the_coupled_plant(plan_path, model, tmp_path):
    s, log = run_fault(plan_path, model, tmp_path, FaultSpec(noise_scale=10.0, seed=3))
    assert s["completed"] and s["safety_events"] == [], s["safety_events"]
    assert max(s["rms_error_true_deg"].values()) < 3.0


def test_actuator_saturation_stops_safely_on_the_coupled_plant(plan_path, model, tmp_path):
    s, log = run_fault(plan_path, model, tmp_path, FaultSpec(saturation_N=20.0))
    assert_safe_stop(s, log, {"saturation"})
    # detected once the actuators have failed to deliver the command by > 30 N for 0.1 s (the
    # commands are clipped to 20 N before the inner force loop; the load cells also carry the rods'
    # weight and inertia, so they read up to ~40 N)
    t_ev = s["safety_events"][0]["time"]
    before = (log["t"] > t_ev - 0.1 + 0.004) & (log["t"] <= t_ev)
    miss = np.max(np.abs(log["F_meas"][1:] - log["F_cmd"][:-1]), axis=1)
    assert np.all(miss[before[1:]] > 30.0)


def test_20_ms_latency_is_survived_on_the_coupled_plant(plan_path, model, tmp_path):
    s, log = run_fault(plan_path, model, tmp_path, FaultSpec(latency=0.020))
    assert s["completed"] and s["safety_events"] == [], s["safety_events"]
    lag = log["t"] - log["t_meas"]
    assert np.max(lag[10:]) == pytest.approx(0.021, abs=0.0015)
    assert max(s["rms_error_true_deg"].values()) < 3.0


def test_spasm_against_the_motion_stops_compliantly_on_the_coupled_plant(plan_path, model, tmp_path):
    def spasm(t, q, qdot):          # 30 N m into dorsiflexion while the plan plantarflexes
        return np.array([-30.0, 0.0]) if t >= 0.4 else np.zeros(2)
    s, log = run_fault(plan_path, model, tmp_path, involuntary=spasm)
    assert_safe_stop(s, log, {"tracking", "moment", "range", "velocity"})
    assert s["safety_events"][0]["time"] >= 0.4
    assert np.min(log["patient_moment_true"][:, 0]) == pytest.approx(-30.0)
    # the stiffness ramps down smoothly to the compliant hold (no step), the foot is let go of
    k = log["K_diag"][log["stopping"].astype(bool), 0]
    assert k[-1] < 0.5 * k[0] and np.max(np.abs(np.diff(k))) < 0.1 * k[0]


def test_plan_outside_the_envelope_never_moves_the_coupled_plant(model, tmp_path):
    from plans import format as P
    from robot_interface.executor import PlanOutsideEnvelope
    from test_executor import make_plan

    path = tmp_path / "fast.json"
    P.save_plan(make_plan(model, duration=0.6, amp=(0.3, 0.1)), path)   # far faster than the actuators
    rec = Recorder()
    with pytest.raises(PlanOutsideEnvelope, match="refused before any motion"):
        run_execute(path, tmp_path / "out", "impedance", "passive", model=model, robot_factory=rec,
                    allow_unsigned=True)
    assert rec.driver.steps == 0 and np.all(rec.driver._cmd == 0)
    assert rec.driver.plant.plant.plant.time == 0.0                     # the coupled plant never stepped
    assert not (tmp_path / "out" / "summary.json").exists()


def test_tension_estimate_error_is_reported_and_covered_by_the_margin(plan_path, model, tmp_path):
    """The executor's online tension estimate (foot pose from lengths, wrench, strap and centre; the
    model's viscoelastic ligaments along it) against the simulated foot's true tensions: reported,
    below the enforced margin, and better than the rotation-only steady-state estimate on the same log."""
    from robot_interface.executor import TENSION_ESTIMATE_MARGIN_N, ligament_tensions

    s = run_execute(plan_path, tmp_path, "impedance", "passive", model=model, robot_factory=Recorder(),
                    allow_unsigned=True)
    assert s["completed"] and s["safety_events"] == []
    lim = s["ligament_tension_limit"]
    assert lim["margin_N"] == TENSION_ESTIMATE_MARGIN_N > 0
    assert lim["enforced_at_N"] == pytest.approx(lim["limit_N"] - lim["margin_N"])
    err = s["tension_estimate_error_N"]
    assert set(err["per_ligament"]) == set(model.ligament_names)
    assert err["covered_by_margin"] and err["max"] < lim["margin_N"]
    assert 0.0 <= err["rms"] <= err["max"]
    pose = s["pose_estimate_error_deg"]
    assert max(pose["theta_a"]["max"], pose["theta_s"]["max"]) < 0.03, pose
    # the same log, the rotation-only estimate: the model's steady state at q from theta alone
    log = dict(np.load(tmp_path / "log.npz"))
    true = log["ligament_tension_true"]
    assert np.max(true) > 2.0                                   # some ligaments are loaded
    plan = json.loads(plan_path.read_text())
    old = ligament_tensions(model, log["theta"], np.asarray(plan["trajectory"]["q_rad"]), log["iteration"],
                            len(plan["trajectory"]["time_s"]))
    new = log["ligament_tension"]
    assert np.max(np.abs(new - true)) == pytest.approx(err["max"])
    assert np.max(np.abs(new - true)) < 0.5 * np.max(np.abs(old - true))
    assert np.sqrt(np.mean((new - true) ** 2)) < np.sqrt(np.mean((old - true) ** 2))
