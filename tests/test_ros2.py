"""ROS 2-ready exports (issue 14 part 5): the JointTrajectory of a plan and the platform's URDF,
parsed with a URDF library (yourdfpy), agree on joint names, zero and limits; the URDF's tree closes
the platform's loops at the configuration robot_interface.urdf.joint_state gives; the ankle form
has OpenSim's names and signs (as opensim_coordinates and the .mot export)."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from anklecore.errors import AnkleRehabError
from cli_run import run_cli
from optimize import export as X
from plans import format as P
from plans.ros2 import parse_joint_names
from robot_interface import urdf as U
from robot_interface.platform import default_platform
from test_optimize_standins import bowl_model

yourdfpy = pytest.importorskip("yourdfpy")   # the test extra


def _plan(side="right", end=(0.35, 0.12), T=0.9):
    """A point-to-point plan (quintic) on the real platform; the foot's rotation is the bowl model's."""
    model = bowl_model()
    model.side = side
    knots = np.linspace(0, T, 9)
    tau = knots / T
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    end = np.asarray(end)
    t, q, qd = P.resample(knots, np.outer(s, end), np.outer(sd, end), 0.003)
    return P.build_plan(t, q, qd, model=model, platform=default_platform(),
                        exercise={"type": "point_to_point", "method": "test"}, limits={}, weights={}, solver={})


@pytest.fixture(scope="module")
def plan():
    return _plan()


@pytest.fixture(scope="module")
def plan_file(plan, tmp_path_factory):
    return P.save_plan(plan, tmp_path_factory.mktemp("ros2") / "plan.json")


def _load_urdf(path):
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False, build_collision_scene_graph=False)


def _prismatic(robot):
    return {name: j for name, j in robot.joint_map.items() if j.type == "prismatic"}


@pytest.mark.parametrize("positions", ["stroke", "length"])
def test_urdf_and_export_agree(plan, plan_file, tmp_path, capsys, positions):
    names = "slider_fl,slider_fr,slider_bl,slider_br"
    code, _, err = run_cli(capsys, "robot", "urdf", "--out", tmp_path / "robot.urdf", "--joint-names", names,
                           "--positions", positions)
    assert code == 0, err
    code, _, err = run_cli(capsys, "export", plan_file, "--format", "ros2", "--joints", "actuators",
                           "--joint-names", names, "--positions", positions, "--out", tmp_path / "traj.yaml")
    assert code == 0, err
    robot = _load_urdf(tmp_path / "robot.urdf")
    msg = yaml.safe_load((tmp_path / "traj.yaml").read_text())
    prismatic = _prismatic(robot)
    assert msg["joint_names"] == names.split(",") and list(prismatic) == names.split(",")
    pos = np.array([p["positions"] for p in msg["points"]])
    vel = np.array([p["velocities"] for p in msg["points"]])
    L = np.asarray(plan["trajectory"]["actuator_lengths_m"])
    lo, hi = plan["limits"]["actuator_length_range_m"]
    zero = lo if positions == "stroke" else 0.0
    np.testing.assert_allclose(pos, L - zero, atol=1e-12)
    assert pos.min() > 0.01 and vel.std() > 0.001   # the plan moves every actuator inside its stroke
    for k, name in enumerate(msg["joint_names"]):
        lim = prismatic[name].limit
        assert lim.lower == pytest.approx(lo - zero, abs=1e-12) and lim.upper == pytest.approx(hi - zero, abs=1e-12)
        assert np.all((pos[:, k] >= lim.lower) & (pos[:, k] <= lim.upper))
        assert np.all(np.abs(vel[:, k]) <= lim.velocity)
        assert lim.velocity == pytest.approx(0.066) and lim.effort == pytest.approx(2000.0)
    header = (tmp_path / "traj.yaml").read_text().splitlines()[:3]
    assert all(line.startswith("# ") for line in header)
    assert (f"length - {lo:.6f} m" in header[2]) if positions == "stroke" else ("actuator length (m)" in header[2])


def test_urdf_tree_closes_the_loops(plan, tmp_path, capsys):
    """At the plan's poses, the configuration joint_state gives puts every rod's S-joint centre on
    its platform S-joint (forward kinematics of the parsed URDF), and its prismatic positions are the export's."""
    platform = default_platform()
    assert run_cli(capsys, "robot", "urdf", "--out", tmp_path / "robot.urdf")[0] == 0
    robot = _load_urdf(tmp_path / "robot.urdf")
    msg = X.ros2_trajectory(plan)
    theta = np.asarray(plan["trajectory"]["platform_euler_xyz_rad"])
    for k in (0, len(theta) // 2, len(theta) - 1):
        state = U.joint_state(platform, theta[k])
        assert set(state) == set(robot.actuated_joint_names)   # every movable joint of the tree
        robot.update_cfg(state)
        for i, name in enumerate(msg["joint_names"]):
            assert state[name] == pytest.approx(msg["points"][k]["positions"][i], abs=1e-12)
            rod = robot.get_transform(f"{name}_rod", "base")[:3, 3]
            sjoint = robot.get_transform(f"{name}_sjoint", "base")[:3, 3]
            np.testing.assert_allclose(rod, sjoint, atol=1e-9)
        # the U-joint base points and the centre of rotation sit where the platform data puts them
        np.testing.assert_allclose(robot.get_transform("actuator_1_ujoint_cross", "base")[:3, 3],
                                   platform.geometry.base_points[0], atol=1e-12)
    # a configuration that is not the closure's (one rod 5 mm longer) opens that loop by 5 mm
    state = U.joint_state(platform, theta[-1])
    state["actuator_2"] += 0.005
    robot.update_cfg(state)
    gap = robot.get_transform("actuator_2_rod", "base")[:3, 3] - robot.get_transform("actuator_2_sjoint", "base")[:3, 3]
    assert np.linalg.norm(gap) == pytest.approx(0.005, abs=1e-9)


def test_urdf_masses_are_the_dynamics_data(tmp_path):
    platform = default_platform()
    path = tmp_path / "robot.urdf"
    path.write_text(U.urdf_text(platform))
    robot = _load_urdf(path)
    dyn = platform.data.dynamics
    ee = robot.link_map["end_effector"].inertial
    assert ee.mass == pytest.approx(dyn.ee_mass)
    np.testing.assert_allclose(ee.inertia, dyn.ee_inertia_com)
    np.testing.assert_allclose(ee.origin[:3, 3], dyn.ee_com_from_centre)
    rod = robot.link_map["actuator_3_rod"].inertial
    assert rod.mass == pytest.approx(dyn.link_distal_mass)
    np.testing.assert_allclose(rod.origin[:3, 3], [0, 0, -dyn.link_distal_com_offset])


@pytest.mark.parametrize("side", ["right", "left"])
def test_ankle_form_has_opensim_names_and_signs(side, tmp_path):
    plan = _plan(side=side, end=(0.25, -0.1), T=0.6)
    s = "r" if side == "right" else "l"
    msg = yaml.safe_load(X.export_plan(plan, "ros2", tmp_path / "ankle.yaml", joints="ankle").read_text())
    assert msg["joint_names"] == [f"ankle_angle_{s}", f"subtalar_angle_{s}"]
    pos = np.array([p["positions"] for p in msg["points"]])
    vel = np.array([p["velocities"] for p in msg["points"]])
    q = np.asarray(plan["trajectory"]["q_rad"])
    np.testing.assert_allclose(pos[:, 0], -q[:, 0], atol=1e-15)      # ankle_angle = -theta_a (dorsiflexion +)
    np.testing.assert_allclose(pos[:, 1], q[:, 1], atol=1e-15)       # subtalar_angle = theta_s
    names, values, speeds = X.opensim_coordinates(plan)
    assert names == msg["joint_names"]
    np.testing.assert_allclose(pos, values, atol=0)
    np.testing.assert_allclose(vel, speeds, atol=0)
    _, cols, mot = X.read_table(X.export_plan(plan, "mot", tmp_path / "plan.mot"))
    assert cols[1:] == msg["joint_names"]
    np.testing.assert_allclose(np.radians(mot[:, 1:]), pos, atol=1e-12)


def test_export_header_and_positions_through_the_api(plan):
    text = X.ros2_text(plan, positions="length")
    body = yaml.safe_load(text)
    np.testing.assert_allclose(body["points"][5]["positions"], plan["trajectory"]["actuator_lengths_m"][5], atol=0)
    no_range = {**plan, "limits": {k: v for k, v in plan["limits"].items() if k != "actuator_length_range_m"}}
    with pytest.raises(AnkleRehabError, match="no actuator length range"):
        X.ros2_trajectory(no_range)
    assert X.ros2_trajectory(no_range, positions="length")["joint_names"] == list(plan["actuator_names"])
    with pytest.raises(AnkleRehabError, match="apply to the ros2 format only"):
        X.export_plan(plan, "csv", "unused.csv", joints="ankle")
    with pytest.raises(AnkleRehabError, match="positions = 'inches'"):
        X.ros2_trajectory(plan, positions="inches")


@pytest.mark.parametrize("text, message", [
    ("a,b,a,c", "'a' is given twice"),
    ("a,b,c", "3 names given"),
    ("a,b,c,d,e", "5 names given"),
    ("a,b c,d,e", "'b c' is not a valid ROS 2 joint name"),
    ("a,,c,d", "'' is not a valid"),
    ("1a,b,c,d", "'1a' is not a valid"),
    ("a__b,c,d,e", "'a__b' is not a valid"),
    (" ", "expected comma-separated joint names"),
])
def test_joint_names_refused(text, message):
    with pytest.raises(AnkleRehabError, match=message):
        parse_joint_names(text, count=4)


def test_cli_refuses_bad_names_and_writes_nothing(plan_file, tmp_path, capsys):
    cases = [
        (["export", plan_file, "--format", "ros2", "--joint-names", "a,b,c", "--out", tmp_path / "t.yaml"],
         "--joint-names: 3 names given (a, b, c), expected 4 (actuators of"),
        (["export", plan_file, "--format", "ros2", "--joints", "ankle", "--joint-names", "a,b,c,d",
          "--out", tmp_path / "t.yaml"], "--joint-names: 4 names given (a, b, c, d), expected 2"),
        (["export", plan_file, "--format", "csv", "--joints", "ankle", "--out", tmp_path / "t.csv"],
         "--joints: only for --format ros2"),
        (["export", plan_file, "--format", "ros2", "--joints", "ankle", "--positions", "length",
          "--out", tmp_path / "t.yaml"], "--positions: applies to --joints actuators only"),
        (["robot", "urdf", "--joint-names", "a,b", "--out", tmp_path / "r.urdf"], "expected 4 (one per actuator"),
        (["robot", "urdf", "--joint-names", "platform_euler_x,b,c,d", "--out", tmp_path / "r.urdf"],
         "joint name 'platform_euler_x' twice"),
        (["robot", "urdf", "--joint-names", "a,b,c,a_ujoint_alpha", "--out", tmp_path / "r.urdf"],
         "joint name 'a_ujoint_alpha' twice"),
    ]
    for argv, message in cases:
        code, _, err = run_cli(capsys, *argv)
        assert code == 2 and message in err, (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_custom_ankle_names(plan_file, tmp_path, capsys):
    code, out, err = run_cli(capsys, "export", plan_file, "--format", "ros2", "--joints", "ankle",
                             "--joint-names", "talocrural,subtalar", "--out", tmp_path / "a.yaml", "--json")
    assert code == 0, err
    msg = yaml.safe_load((tmp_path / "a.yaml").read_text())
    assert msg["joint_names"] == ["talocrural", "subtalar"]
    assert "OpenSim coordinates (rad)" in (tmp_path / "a.yaml").read_text().splitlines()[2]


def test_urdf_json_states_the_limits(tmp_path, capsys):
    import json

    code, out, err = run_cli(capsys, "robot", "urdf", "--positions", "length", "--out", tmp_path / "r.urdf", "--json")
    assert code == 0, err
    info = json.loads(out)
    platform = default_platform()
    assert info["joint_names"] == list(platform.names) and info["positions"] == "length"
    assert (info["lower_m"], info["upper_m"]) == platform.length_range and info["zero_length_m"] == 0.0
    assert info["velocity_m_s"] == platform.speed_max and info["effort_N"] == platform.geometry.force_max
    assert "length (m) between the U-joint and S-joint centres" in (tmp_path / "r.urdf").read_text()
