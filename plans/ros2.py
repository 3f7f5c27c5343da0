"""The ROS 2 side of the plan contract: joint names and the actuator position convention shared by
the trajectory export (optimize.export) and the robot description (robot_interface.urdf), so the
``JointTrajectory`` a plan exports and the URDF a ``joint_trajectory_controller`` is configured from
name and measure the same joints the same way (docs/ros2.rst).

Actuator positions:

``stroke`` (default)
    the rod's extension from the retracted length, ``s_i = l_i - l_min`` (m), with ``l_min`` the
    shortest length every actuator reaches (``Platform.length_range[0]``, recorded in a plan as
    ``limits.actuator_length_range_m[0]``); the URDF's prismatic joints are at 0 there and span
    ``[0, l_max - l_min]``.
``length``
    the absolute distance ``l_i`` (m) between the U-joint and S-joint centres (thesis (3.3)), as the
    plan stores it; the URDF's prismatic joints span ``[l_min, l_max]``.
"""
from __future__ import annotations

import re
from typing import Sequence

from anklecore.errors import AnkleRehabError

POSITION_CONVENTIONS = ("stroke", "length")
JOINT_SETS = ("actuators", "ankle")

# A ROS 2 name token (rcl's rules for a name without a namespace): a letter or underscore first, then
# letters, digits and single underscores; what controller parameter files and URDF tools accept.
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
NAME_MAX_CHARS = 255


def check_joint_names(names: Sequence[str], what: str = "--joint-names", count: int | None = None) -> tuple[str, ...]:
    """The names as a tuple if each is a valid ROS 2 name token, all differ and (if given) there
    are ``count`` of them; else AnkleRehabError naming the first fault."""
    names = tuple(names)
    for name in names:
        if not isinstance(name, str) or not _NAME.match(name) or "__" in name or len(name) > NAME_MAX_CHARS:
            raise AnkleRehabError(
                f"{what}: {name!r} is not a valid ROS 2 joint name (a letter or '_' first, then letters, "
                f"digits and single '_', at most {NAME_MAX_CHARS} characters)")
    seen = set()
    for name in names:
        if name in seen:
            raise AnkleRehabError(f"{what}: {name!r} is given twice; joint names must be unique")
        seen.add(name)
    if count is not None and len(names) != count:
        raise AnkleRehabError(f"{what}: {len(names)} names given ({', '.join(names)}), expected {count}")
    return names


def parse_joint_names(text: str, what: str = "--joint-names", count: int | None = None) -> tuple[str, ...]:
    """``"a,b,c,d"`` -> ``("a", "b", "c", "d")`` checked by :func:`check_joint_names`."""
    if not isinstance(text, str) or not text.strip():
        raise AnkleRehabError(f"{what}: expected comma-separated joint names, got {text!r}")
    return check_joint_names([part.strip() for part in text.split(",")], what, count)


def check_convention(positions: str, what: str = "--positions") -> str:
    if positions not in POSITION_CONVENTIONS:
        raise AnkleRehabError(f"{what} = {positions!r}: allowed {', '.join(POSITION_CONVENTIONS)}")
    return positions
