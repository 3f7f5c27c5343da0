"""A URDF of the 4-link U-P-S platform (thesis Ch 3), for ROS 2: a ``joint_trajectory_controller``
configured with its prismatic joints takes the trajectories of ``anklerehab export --format ros2``
as they are (same names, same zero, positions within the joint limits; plans.ros2, docs/ros2.rst).

The mechanism is a closed chain, a URDF a tree. The tree here, rooted at ``base`` (the robot base
frame of robot_interface.platform: origin O, z from the base towards the foot plate):

* each actuator ``<name>`` is its own open chain ``base`` -> ``<name>_ujoint_alpha`` (revolute,
  about the mount's x axis, at B_i, mount frame ``Platform.ujoint_mount``) -> ``<name>_ujoint_beta``
  (revolute, the cross's y axis) -> ``<name>_cylinder`` -> ``<name>`` (prismatic, along the link)
  -> ``<name>_rod``, whose origin is the rod's S-joint centre;
* the end effector hangs on the spherical joint about the centre of rotation A as three revolute
  joints ``platform_euler_x/y/z`` (the platform's XYZ intrinsic Euler angles, R = Rx Ry Rz);
  a fixed frame ``<name>_sjoint`` on it marks each platform S-joint centre P_i;
* the loop closure is not in the tree: the S-joints require the origin of ``<name>_rod`` to be that
  of ``<name>_sjoint``, for every actuator. :func:`joint_state` gives the configuration of every
  joint that satisfies it at a platform orientation (tests/test_ros2.py checks it by forward
  kinematics of the parsed URDF).

Only the prismatic joints are actuated (effort = the actuator force limit, velocity = its top
speed); the U-joints and the Euler joints are passive (effort and velocity 0). Masses from the
Ch 8 rigid-body model (data/platform.yaml ``dynamics``): the end effector, and each rod's mass
distal to its load cell as a point at ``link_distal_com_offset`` from S_i; the cylinders and U-joint
crosses carry no inertial (that model neglects them).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from anklecore import __version__
from anklecore.errors import AnkleRehabError
from plans.ros2 import check_convention, check_joint_names
from robot_interface.platform import Platform

EULER_JOINTS = ("platform_euler_x", "platform_euler_y", "platform_euler_z")
ROBOT_NAME = "anklerehab_platform"


def _f(v: float) -> str:
    return repr(float(v))


def _vec(v) -> str:
    return " ".join(_f(x) for x in np.asarray(v, float).ravel())


def _rpy(R: np.ndarray) -> str:
    # URDF rpy: fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll) (scipy's extrinsic "xyz")
    return _vec(Rotation.from_matrix(R).as_euler("xyz"))


def prismatic_zero(platform: Platform, positions: str = "stroke") -> float:
    """The length (m) at which the prismatic joints read 0: the retracted length l_min of
    ``Platform.length_range`` for ``stroke``, 0 for ``length`` (plans.ros2)."""
    return platform.length_range[0] if check_convention(positions) == "stroke" else 0.0


def prismatic_limits(platform: Platform, positions: str = "stroke") -> tuple[float, float]:
    """(lower, upper) of every prismatic joint in the convention ``positions`` (m): the stroke every
    actuator reaches, ``Platform.length_range``, less :func:`prismatic_zero`."""
    lo, hi = platform.length_range
    z = prismatic_zero(platform, positions)
    return lo - z, hi - z


def _names(platform: Platform, joint_names: Sequence[str] | None) -> tuple[str, ...]:
    names = platform.names if joint_names is None else joint_names
    names = check_joint_names(names, "joint names", count=platform.n_links)
    every = [*EULER_JOINTS, *(f"{n}{s}" for n in names for s in ("", "_ujoint_alpha", "_ujoint_beta", "_sjoint_fixed"))]
    links = ["base", "end_effector", *(f"{j}_link" for j in EULER_JOINTS[:2]),
             *(f"{n}{s}" for n in names for s in ("_ujoint_cross", "_cylinder", "_rod", "_sjoint"))]
    for kind, items in (("joint", every), ("link", links)):
        dup = sorted({x for x in items if items.count(x) > 1})
        if dup:
            raise AnkleRehabError(f"joint names: the URDF would have the {kind} name {dup[0]!r} twice; choose other names")
    return names


def _inertial(link: ET.Element, mass: float, com, inertia) -> None:
    el = ET.SubElement(link, "inertial")
    ET.SubElement(el, "origin", xyz=_vec(com), rpy="0 0 0")
    ET.SubElement(el, "mass", value=_f(mass))
    I = np.asarray(inertia, float)
    ET.SubElement(el, "inertia", ixx=_f(I[0, 0]), ixy=_f(I[0, 1]), ixz=_f(I[0, 2]),
                  iyy=_f(I[1, 1]), iyz=_f(I[1, 2]), izz=_f(I[2, 2]))


def _joint(robot, name, kind, parent, child, xyz=(0, 0, 0), rpy="0 0 0", axis=None, limit=None):
    j = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    ET.SubElement(j, "origin", xyz=_vec(xyz), rpy=rpy)
    if axis is not None:
        ET.SubElement(j, "axis", xyz=_vec(axis))
    if limit is not None:
        lower, upper, effort, velocity = limit
        ET.SubElement(j, "limit", lower=_f(lower), upper=_f(upper), effort=_f(effort), velocity=_f(velocity))
    return j


def urdf_text(platform: Platform, joint_names: Sequence[str] | None = None, positions: str = "stroke",
              robot_name: str = ROBOT_NAME) -> str:
    """The platform as URDF (module docstring): prismatic joints named ``joint_names`` (default
    ``Platform.names``, the plans' ``actuator_names``), measured as ``positions``."""
    names = _names(platform, joint_names)
    g = platform.geometry
    dyn = platform.data.dynamics if platform.data is not None else None
    zero = prismatic_zero(platform, positions)
    lower, upper = prismatic_limits(platform, positions)
    robot = ET.Element("robot", name=robot_name)
    what = ("stroke (m) from the retracted length %.6f m" % zero if positions == "stroke"
            else "length (m) between the U-joint and S-joint centres")
    robot.append(ET.Comment(
        f" anklerehab {__version__}: the 4-link U-P-S platform ({platform.source}). Prismatic joints "
        f"{', '.join(names)}: positions = actuator {what}, limits [{lower:.6f}, {upper:.6f}] m, "
        f"{g.speed_max:g} m/s, {g.force_max:g} N. Closed chain as a tree: each actuator its own chain "
        f"base -> U-joint (2 revolute) -> cylinder -> prismatic -> rod; the end effector on the spherical joint "
        f"about the centre of rotation as 3 revolute joints (XYZ Euler). Loop closure (not in the tree): "
        f"the origin of <name>_rod coincides with that of <name>_sjoint. Passive joints: effort 0, velocity 0. "))
    ET.SubElement(robot, "link", name="base")
    # the spherical joint about A: XYZ intrinsic Euler angles, the chain x -> y -> z
    y_max = g.euler_y_max
    euler_limits = ((-math.pi, math.pi), (-y_max, y_max), (-math.pi, math.pi))
    parents = ["base", f"{EULER_JOINTS[0]}_link", f"{EULER_JOINTS[1]}_link"]
    children = [f"{EULER_JOINTS[0]}_link", f"{EULER_JOINTS[1]}_link", "end_effector"]
    for k, (jn, (lo, hi)) in enumerate(zip(EULER_JOINTS, euler_limits)):
        if k < 2:
            ET.SubElement(robot, "link", name=children[k])
        _joint(robot, jn, "revolute", parents[k], children[k], xyz=g.centre if k == 0 else (0, 0, 0),
               axis=np.eye(3)[k], limit=(lo, hi, 0.0, 0.0))
    ee = ET.SubElement(robot, "link", name="end_effector")
    if dyn is not None:  # platform frame = base axes at neutral, origin A
        _inertial(ee, dyn.ee_mass, dyn.ee_com_from_centre, dyn.ee_inertia_com)
    for i, n in enumerate(names):
        M = platform.ujoint_mount(i)
        ET.SubElement(robot, "link", name=f"{n}_ujoint_cross")
        ET.SubElement(robot, "link", name=f"{n}_cylinder")
        rod = ET.SubElement(robot, "link", name=f"{n}_rod")
        if dyn is not None:
            _inertial(rod, dyn.link_distal_mass, (0, 0, -dyn.link_distal_com_offset), np.zeros((3, 3)))
        ET.SubElement(robot, "link", name=f"{n}_sjoint")
        ujoint = (-g.ujoint_max, g.ujoint_max, 0.0, 0.0)
        _joint(robot, f"{n}_ujoint_alpha", "revolute", "base", f"{n}_ujoint_cross", xyz=g.base_points[i],
               rpy=_rpy(M), axis=(1, 0, 0), limit=ujoint)
        _joint(robot, f"{n}_ujoint_beta", "revolute", f"{n}_ujoint_cross", f"{n}_cylinder", axis=(0, 1, 0), limit=ujoint)
        _joint(robot, n, "prismatic", f"{n}_cylinder", f"{n}_rod", xyz=(0, 0, zero), axis=(0, 0, 1),
               limit=(lower, upper, g.force_max, g.speed_max))
        _joint(robot, f"{n}_sjoint_fixed", "fixed", "end_effector", f"{n}_sjoint", xyz=g.platform_points[i] - g.centre)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def joint_state(platform: Platform, theta, joint_names: Sequence[str] | None = None,
                positions: str = "stroke") -> dict[str, float]:
    """Every joint of :func:`urdf_text` at the platform orientation ``theta`` (XYZ Euler, rad), the
    loop closed: the prismatic positions from the lengths (3.3), the U-joint angles alpha, beta of
    (8.7)/(8.21) (``Platform.f_kinematics``), the Euler angles themselves (what a
    ``robot_state_publisher`` needs to draw the whole mechanism)."""
    names = _names(platform, joint_names)
    rep = platform.pose(theta)
    zero = prismatic_zero(platform, positions)
    state = dict(zip(EULER_JOINTS, (float(v) for v in rep.theta)))
    for i, n in enumerate(names):
        state[n] = float(rep.lengths[i] - zero)
        state[f"{n}_ujoint_alpha"] = float(rep.ujoint_angles[i, 0])
        state[f"{n}_ujoint_beta"] = float(rep.ujoint_angles[i, 1])
    return state
