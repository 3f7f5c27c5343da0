"""Faults the execution stack must survive, in simulation (a 2 s plan each): sensor dropout, a
stuck sensor, NaN, ten times the noise, actuator saturation, 20 ms of latency, a 30 N m spasm against
the motion, a plan outside the envelope. In every case no limit is exceeded, the command never
jumps, a safe stop happens where continuing is unsafe (with the right reason) and the log is kept."""
from __future__ import annotations

import numpy as np
import pytest

from robot_interface.driver import FaultInjectingDriver, FaultSpec, SimulatedRobot
from robot_interface.executor import ExecutionSettings, PlanOutsideEnvelope, execute
from robot_interface.safety import SafetyLimits
from test_executor import make_plan, plan, robot  # noqa: F401  (fixtures; model from conftest)
from test_impedance import ForceControlledPlant


def run(robot, plan, faults=FaultSpec(), spasm=None):
    plat, dyn = robot
    fp = ForceControlledPlant(plat, dyn)
    if spasm is not None:
        fp.plant.patient_moment = spasm
    drv = FaultInjectingDriver(SimulatedRobot(fp, control_period=0.003), faults)
    limits = SafetyLimits.from_platform(plat.geometry)
    res = execute(plan, drv, plat, dyn, ExecutionSettings(), limits=limits)
    return res, limits, fp


def assert_safe(res, limits, fp):
    L = res.log
    assert L["t"].size > 10                                          # the log is kept
    assert np.max(np.abs(L["F_cmd"])) <= limits.force_max
    # true plant state: within the stroke and the force limit, speed within the actuator's
    l_true, F_true = fp.plant.measure()
    assert np.all(l_true > limits.length_min) and np.all(l_true < limits.length_max)
    assert np.max(np.abs(F_true)) < limits.force_max
    dF = np.abs(np.diff(L["F_cmd"], axis=0))
    assert np.max(dF) <= limits.force_rate_max * 0.003 + 1e-9        # never a jump, never a drop
    for ev in res.summary()["safety_events"]:
        assert set(ev) == {"time", "kind", "reason"} and ev["reason"]


def assert_stopped(res, kinds):
    s = res.summary()
    assert res.stopped and not res.completed
    assert s["safety_events"][0]["kind"] in kinds, s["safety_events"]
    L = res.log
    stop = np.flatnonzero(L["stopping"])
    assert stop.size * 0.003 >= 0.5                                 # ramp + hold were run and logged
    # the hold still carries the foot: the vertical force is not dropped
    assert np.linalg.norm(L["F_cmd"][-1]) > 50.0


def test_sensor_dropout_triggers_the_watchdog(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(dropout=(0.6, 1.2)))
    assert_safe(res, limits, fp)
    assert_stopped(res, {"timeout"})
    ev = res.safety_events[0]
    assert 0.6 + limits.sensor_timeout - 0.004 <= ev.t <= 0.6 + limits.sensor_timeout + 0.01


def test_stuck_length_sensor_is_detected(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(stuck=(0.5, "lengths", 2)))
    assert_safe(res, limits, fp)
    assert_stopped(res, {"stuck"})
    assert "actuator 3" in res.safety_events[0].reason


def test_nan_in_a_load_cell_stops(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(nan=(0.7, "forces", 1)))
    assert_safe(res, limits, fp)
    assert_stopped(res, {"nan"})


def test_ten_times_the_noise_is_survived(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(noise_scale=10.0, seed=4))
    assert_safe(res, limits, fp)
    assert res.completed, res.summary()["safety_events"]
    assert res.summary()["rms_error_deg"]["x"] < 10.0


def test_actuator_saturation_stops_safely(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(saturation_N=10.0))
    assert_safe(res, limits, fp)
    assert_stopped(res, {"saturation"})


def test_20_ms_latency_is_survived(robot, plan):
    res, limits, fp = run(robot, plan, FaultSpec(latency=0.020))
    assert_safe(res, limits, fp)
    assert res.completed, res.summary()["safety_events"]
    lag = res.log["t"] - res.log["t_meas"]
    assert np.max(lag[10:]) == pytest.approx(0.021, abs=0.0015)


def test_spasm_against_the_motion_stops_compliantly(robot, plan):
    def spasm(t, theta, omega):      # 30 N m into dorsiflexion while the plan plantarflexes
        return np.array([-30.0, 0.0, 0.0]) if t >= 0.4 else np.zeros(3)
    res, limits, fp = run(robot, plan, spasm=spasm)
    assert_safe(res, limits, fp)
    assert_stopped(res, {"tracking", "moment", "range", "velocity"})
    L = res.log
    # the stiffness ramps down smoothly to the compliant hold (no step)
    k = L["K_diag"][L["stopping"].astype(bool), 0]
    assert k[-1] < 0.5 * k[0] and np.max(np.abs(np.diff(k))) < 0.1 * k[0]


def test_plan_outside_the_envelope_never_moves(robot, model):  # noqa: F811
    plat, dyn = robot
    fast = make_plan(model, duration=0.6, amp=(0.3, 0.1))
    sim = SimulatedRobot(ForceControlledPlant(plat, dyn), control_period=0.003)
    with pytest.raises(PlanOutsideEnvelope, match="velocity"):
        execute(fast, FaultInjectingDriver(sim, FaultSpec()), plat, dyn)
    assert sim.steps == 0
