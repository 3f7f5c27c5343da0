"""The therapist's exercise types and the planning limits at the command line (``anklerehab plan
--method collocation --exercise ... --limits FILE``), on the default model."""
import math

import numpy as np
import pytest
from standins import FunctionPlatform

from robot_interface.platform import default_platform

from anklecore.errors import AnkleRehabError
from optimize import collocation as C
from anklerehab.commands.plan import build_exercise
from plans.format import load_plan


def _plan(tmp_path, *args):
    from anklerehab.cli import main

    out = tmp_path / "plan.json"
    main(["plan", "--method", "collocation", *args, "--out", str(out)])
    return load_plan(out)


def test_cyclic_dorsi_plantar_plan_under_a_limits_file(tmp_path):
    limits = tmp_path / "limits.yaml"
    limits.write_text("velocity_max_deg_s: 30\nactuator_speed_max_m_s: 0.04\nrange_deg: {ankle: [-12, 14]}\n")
    plan = _plan(tmp_path, "--exercise", "dorsi_plantar", "--amplitude", "10,0", "--duration", "2.5",
                 "--intervals", "24", "--limits", str(limits))
    q = np.asarray(plan["trajectory"]["q_rad"])
    qd = np.asarray(plan["trajectory"]["qdot_rad_s"])
    t = np.asarray(plan["trajectory"]["time_s"])
    assert plan["exercise"]["type"] == "dorsi_plantar" and plan["exercise"]["cyclic"] is False
    np.testing.assert_allclose(q[[0, -1]], 0.0, atol=1e-9)               # from rest at --from, back to rest
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-9)
    # it passes both turning points of the cycle at a quarter and three quarters of the duration
    for frac, target in ((0.25, 10.0), (0.75, -10.0)):
        k = int(np.argmin(np.abs(t - frac * t[-1])))
        assert math.degrees(q[k, 0]) == pytest.approx(target, abs=0.05)
    # the file's limits are obeyed and recorded (velocity: up to the resampling between nodes)
    assert np.degrees(np.abs(qd)).max() <= 30.0 * 1.01
    assert np.degrees(q[:, 0]).min() >= -12.0 - 1e-6 and np.degrees(q[:, 0]).max() <= 14.0 + 1e-6
    assert np.abs(np.asarray(plan["trajectory"]["actuator_velocities_m_s"])).max() <= 0.04
    assert plan["limits"]["velocity_max_rad_s"] == pytest.approx(math.radians(30.0))
    assert plan["limits"]["actuator_speed_max_m_s"] == 0.04
    assert plan["limits"]["q_lower_rad"][0] == pytest.approx(math.radians(-12.0))


def test_waypoints_plan_passes_its_via_point(tmp_path):
    plan = _plan(tmp_path, "--exercise", "waypoints", "--to", "15,0", "--via", "8,8", "--duration", "2",
                 "--intervals", "20")
    q, t = np.asarray(plan["trajectory"]["q_rad"]), np.asarray(plan["trajectory"]["time_s"])
    k = int(np.argmin(np.abs(t - 0.5 * t[-1])))                          # equally spaced waypoints
    np.testing.assert_allclose(np.degrees(q[k]), [8.0, 8.0], atol=0.05)
    np.testing.assert_allclose(np.degrees(q[-1]), [15.0, 0.0], atol=1e-5)


def test_periodic_cycle_plan(tmp_path):
    plan = _plan(tmp_path, "--exercise", "inversion_eversion", "--amplitude", "0,8", "--duration", "2.5",
                 "--intervals", "24", "--periodic")
    q, qd = np.asarray(plan["trajectory"]["q_rad"]), np.asarray(plan["trajectory"]["qdot_rad_s"])
    assert plan["exercise"]["cyclic"] is True
    np.testing.assert_allclose(q[-1], q[0], atol=1e-6)                   # periodic: it ends where it starts,
    np.testing.assert_allclose(qd[-1], qd[0], atol=1e-6)                 # at the same velocity
    assert math.degrees(np.abs(qd[0]).max()) > 1.0                       # ... which is not rest


def test_exercise_requests_build_the_intended_structure():
    ex = build_exercise("hold", (0.0, 0.0), (0.3, 0.1), duration=2.0, hold_s=3.0)
    assert ex.duration_s == pytest.approx(5.0) and ex.hold_fraction == pytest.approx(0.6)
    ex = build_exercise("circumduction", (0.05, 0.0), (0.05, 0.0), duration=4.0, amplitude=(0.2, 0.1),
                        periodic=True)
    assert ex.cyclic and np.allclose(ex.points[0], ex.points[-1])
    assert np.allclose(np.ptp(ex.points, axis=0), [0.4, 0.2])           # semi-axes about --from
    # rest to rest (the default): out from --from to the ellipse, around, and back, timed by length
    ex = build_exercise("circumduction", (0.05, 0.0), (0.05, 0.0), duration=4.0, amplitude=(0.2, 0.1))
    assert not ex.cyclic and np.allclose(ex.points[[0, -1]], [0.05, 0.0])
    assert np.allclose(np.ptp(ex.points, axis=0), [0.4, 0.2])
    fr = np.array([w[0] for w in ex.waypoints])
    seg = np.linalg.norm(np.diff(ex.points, axis=0), axis=1)
    np.testing.assert_allclose(np.diff(fr), seg / seg.sum())
    # without a duration: a minimum-jerk move at a 20 deg/s peak path speed over the waypoint polygon
    ex = build_exercise("point_to_point", (0.0, 0.0), (math.radians(30), 0.0))
    assert ex.duration_s == pytest.approx(1.875 * 30 / 20)


@pytest.mark.parametrize("kwargs, message", [
    (dict(kind="waypoints"), "needs --via"),
    (dict(kind="point_to_point", via=[(0.1, 0.1)]), "--via is for --exercise waypoints"),
    (dict(kind="dorsi_plantar"), "needs --amplitude"),
    (dict(kind="inversion_eversion", amplitude=(0.2, 0.0)), "needs a positive S"),
    (dict(kind="hold", hold_s=-1.0), "hold time"),
    (dict(kind="hold", amplitude=(0.1, 0.1), hold_s=1.0), "--amplitude is for the cyclic"),
    (dict(kind="waypoints", via=[(0.1, 0.1)], periodic=True), "--periodic is for the cyclic"),
    (dict(kind="spiral"), "allowed point_to_point"),
])
def test_bad_exercise_requests_are_refused(kwargs, message):
    kind = kwargs.pop("kind")
    with pytest.raises(AnkleRehabError, match=message):
        build_exercise(kind, (0.0, 0.0), (0.2, 0.1), **kwargs)


@pytest.mark.parametrize("data, message", [
    ({"velocity_max": 10}, "unknown field"),
    ({"jerk_max_deg_s3": -5}, "jerk_max_deg_s3 = -5"),
    ({"actuator_force_max_N": "lots"}, "actuator_force_max_N = 'lots'"),
    ({"ligament_force_max_N": {"XYZ": 10}}, "unknown ligament 'XYZ'"),
    ({"ligament_force_max_N": {"CFL": 0}}, "CFL"),
    ({"range_deg": {"ankle": [10, -10]}}, "range_deg.ankle"),
    ({"range_deg": {"ankle": [-10, 70]}}, "within the model range"),
    ({"range_deg": {"knee": [0, 10]}}, "ankle and/or subtalar"),
    ([1, 2], "expected a mapping"),
])
def test_bad_limits_files_are_refused(model, data, message):
    with pytest.raises(AnkleRehabError, match=message) as info:
        C.limits_from_mapping(data, model, where="lim.yaml")
    assert str(info.value).startswith("lim.yaml")


def test_cli_refuses_inconsistent_requests_and_writes_nothing(tmp_path):
    import subprocess
    import sys

    cases = [
        (["--exercise", "waypoints", "--via", "5,5"], "needs --method collocation"),
        (["--method", "collocation", "--exercise", "dorsi_plantar", "--amplitude", "10,0", "--to", "5,5"],
         "--to is not used"),
        (["--method", "collocation", "--limits", str(tmp_path / "missing.yaml")], "cannot read limits file"),
    ]
    for args, message in cases:
        p = subprocess.run([sys.executable, "-c", "from anklerehab.cli import main; main()", "plan", *args,
                            "--out", str(tmp_path / "plan.json")], capture_output=True, text=True, timeout=300)
        assert p.returncode != 0 and message in p.stderr, (args, p.stderr)
    assert not (tmp_path / "plan.json").exists()


def test_spline_plan_respects_the_actuators_top_speed(tmp_path, model):
    """The default duration is lengthened until no actuator exceeds its top speed; a duration asked
    for that would need more is refused, naming the shortest allowed one, and nothing is written."""
    from plans import format as PL
    from anklerehab.commands.plan import run_plan

    real = default_platform()
    slow = FunctionPlatform(real.lengths, real.jacobian, real.n_links, length_range=real.length_range,
                                 speed_max=0.01)
    target = (math.radians(20), math.radians(10))
    out = tmp_path / "slow.json"
    summary = run_plan((0.0, 0.0), target, model=model, platform=slow, out=out, plots=False)
    plan = load_plan(out)
    speed = np.abs(np.asarray(plan["trajectory"]["actuator_velocities_m_s"])).max()
    assert 0.0097 < speed <= 0.01                        # lengthened just enough (1 % margin)
    fast = run_plan((0.0, 0.0), target, model=model, platform=real, plots=False)
    assert summary["duration_s"] > 2.5 * fast["duration_s"]
    with pytest.raises(AnkleRehabError, match=r"--duration = 2 s: .* top speed 0.01 m/s; allowed >= \d"):
        run_plan((0.0, 0.0), target, duration=2.0, model=model, platform=slow, out=tmp_path / "no.json")
    assert not (tmp_path / "no.json").exists()


def test_collocation_plan_keeps_the_platforms_top_speed(tmp_path):
    """Found by executing one: a 15 deg dorsi/plantar cycle at the default duration needs an actuator
    4 speed of 0.0675 m/s without the limit, and the executor refuses such a plan (0.066 m/s)."""
    from plans import format as PL

    plan = _plan(tmp_path, "--exercise", "dorsi_plantar", "--amplitude", "15,0")
    top = default_platform().speed_max
    speed = np.abs(np.asarray(plan["trajectory"]["actuator_velocities_m_s"])).max()
    assert speed <= top and plan["limits"]["actuator_speed_max_m_s"] == top
    assert speed > 0.9 * top  # the limit is active: this cycle wants more


def test_poses_out_of_the_robots_reach_are_refused_before_any_work(tmp_path, model):
    """The thesis's Table 6.3 target (40, 25) deg is a pose the platform cannot take (actuator 1
    below its stroke): refused with the pose, actuator, length and stroke named."""
    from anklerehab.commands.plan import run_plan

    out = tmp_path / "p.json"
    with pytest.raises(AnkleRehabError, match=r"cannot reach --to \(40.0, 25.0\) deg.*actuator 1 length 0.34\d+ m "
                                              r"is outside its stroke \[0.3625, 0.4625\] m"):
        run_plan((0.0, 0.0), (math.radians(40), math.radians(25)), model=model, out=out)
    with pytest.raises(AnkleRehabError, match=r"cannot reach --via 1"):
        run_plan((0.0, 0.0), (0.2, 0.1), method="collocation", exercise="waypoints",
                 via=[(math.radians(40), math.radians(25))], model=model, out=out)
    assert not out.exists()


def test_spline_path_that_leaves_the_stroke_is_refused(tmp_path, model):
    """A stand-in platform whose actuator 1 dips below its stroke half way along the X Euler angle
    of the path while both ends are inside: the key-point path is refused, nothing is written."""
    from anklecore.errors import SolverError
    from plans import format as PL
    from anklerehab.commands.plan import run_plan

    real = default_platform()
    x_end = 0.38  # about the foot X angle of the (20, 10) deg target

    def lengths(e):
        L = real.lengths(e)
        L[0] = 0.40 - 2.0 * e[0] * (x_end - e[0])  # 0.40 m at both ends, ~0.33 m mid-path
        return L

    def jacobian(e):
        J = real.jacobian(e)
        J[0] = [-2.0 * (x_end - 2 * e[0]), 0.0, 0.0]
        return J

    dipping = FunctionPlatform(lengths, jacobian, real.n_links, length_range=(0.36, 0.47),
                                    speed_max=real.speed_max)
    out = tmp_path / "p.json"
    with pytest.raises(SolverError, match=r"optimal path passes .* actuator 1 length 0\.3\d+ m is outside its "
                                          r"stroke \[0.3600, 0.4700\] m.*--method collocation"):
        run_plan((0.0, 0.0), (math.radians(20), math.radians(10)), model=model, platform=dipping, out=out)
    assert not out.exists()


def test_collocation_plans_for_the_platform_it_is_given(model):
    """The planner optimises for the robot it is handed, not for the default one: a platform whose
    actuators are half as fast gives a slower plan that keeps that platform's top speed (the old
    command line checked the plan against one robot and optimised it for the default)."""
    from anklerehab.commands.plan import run_plan
    from robot_interface.platform import Platform

    real = default_platform()
    slow = Platform(real.geometry.replace(speed_max=0.5 * real.speed_max), source="test: half-speed actuators")
    summary = run_plan((0.0, 0.0), (0.0, 0.0), method="collocation", exercise="dorsi_plantar",
                       amplitude=(math.radians(15), 0.0), duration=3.0, model=model, platform=slow, plots=False)
    assert summary["success"]
    assert summary["actuator_speed_max_m_s"] == pytest.approx(slow.speed_max)
    assert summary["actuator_speed_peak_m_s"] <= slow.speed_max * (1 + 1e-3)


def test_plans_compile_nothing_unless_asked(tmp_path, model, monkeypatch):
    """Without --compile (build_compiled) a model whose code is not compiled yet is solved with the
    casadi functions: no compiler runs, whether the spline or the collocation plans it."""
    from anklecore import compiled
    from anklerehab.commands.plan import run_plan

    cache = tmp_path / "cache"
    monkeypatch.setenv(compiled.CACHE_ENV, str(cache))
    ran = []
    monkeypatch.setattr(compiled, "_compile_source", lambda *a, **k: ran.append(a[-1]))
    s = run_plan((0.0, 0.0), (math.radians(12), math.radians(6)), model=model, out=tmp_path / "s.json", plots=False)
    c = run_plan((0.0, 0.0), (math.radians(12), math.radians(6)), method="collocation", duration=1.5, model=model,
                 out=tmp_path / "c.json", plots=False)
    assert s["success"] and c["success"] and ran == []
    assert not cache.exists() or not list(cache.glob("*.so"))
