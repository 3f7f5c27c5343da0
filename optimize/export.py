"""Exports of an exercise plan: OpenSim ``.mot`` (IK coordinates, degrees) and ``.sto`` (v3
states table, radians; the robot's columns in a ``_robot.sto`` of their own), ROS 2
``trajectory_msgs/JointTrajectory`` YAML (the actuators, as stroke or length, or the ankle
coordinates; plans.ros2 and docs/ros2.rst), and CSV. Every file is written atomically (anklecore.io), so a
failure leaves no partial file.

Coordinates follow OpenSim/myo-sim: ``ankle_angle_<s> = -theta_a`` (dorsiflexion positive) and
``subtalar_angle_<s> = +theta_s`` (docs/design.md).
"""
from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from anklecore import __version__
from anklecore.errors import AnkleRehabError
from anklecore.io import write_text_atomic
from plans.ros2 import JOINT_SETS, check_convention, check_joint_names

FORMATS = ("mot", "sto", "ros2", "csv")


def _side_suffix(plan) -> str:
    return "r" if plan.get("side", "right") == "right" else "l"


def opensim_coordinates(plan):
    """(names, values rad (n x 2), speeds rad/s (n x 2)) in OpenSim's coordinate convention."""
    s = _side_suffix(plan)
    q = np.asarray(plan["trajectory"]["q_rad"], float)
    qd = np.asarray(plan["trajectory"]["qdot_rad_s"], float)
    sign = np.array([-1.0, 1.0])
    return [f"ankle_angle_{s}", f"subtalar_angle_{s}"], q * sign, qd * sign


def _table(header_lines, columns, rows) -> str:
    out = io.StringIO()
    for line in header_lines:
        out.write(line + "\n")
    out.write("endheader\n")
    out.write("\t".join(columns) + "\n")
    for r in rows:
        out.write("\t".join(repr(float(v)) for v in r) + "\n")
    return out.getvalue()


def mot_text(plan) -> str:
    """OpenSim IK motion file (the ``Coordinates`` / version 1 header, degrees)."""
    names, q, _ = opensim_coordinates(plan)
    t = np.asarray(plan["trajectory"]["time_s"], float)
    rows = np.column_stack([t, np.degrees(q)])
    header = ["Coordinates", "version=1", f"nRows={rows.shape[0]}", f"nColumns={rows.shape[1]}", "inDegrees=yes"]
    return _table(header, ["time", *names], rows)


# the OpenSim version the .sto layout was checked against, written when opensim is not installed
OPENSIM_FORMAT_VERSION = "4.6"


def opensim_version() -> str:
    """The installed opensim package's version (read from its metadata: importing opensim next to
    our casadi is impossible, see biomech.opensim_export), else OPENSIM_FORMAT_VERSION."""
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version("opensim")
    except PackageNotFoundError:
        return OPENSIM_FORMAT_VERSION


def robot_sto_path(path) -> Path:
    """Where the robot's columns of a ``.sto`` export go: ``<stem>_robot.sto`` beside it."""
    path = Path(path)
    return path.with_name(f"{path.stem}_robot{path.suffix or '.sto'}")


def _sto_header(plan, title: str, n_states: int | None) -> list[str]:
    # A states file carries the keys of a Moco trajectory file (MocoTrajectory reads the num_* counts).
    counts = [] if n_states is None else [f"num_states={n_states}", "num_controls=0", "num_multipliers=0",
                                          "num_derivatives=0", "num_slacks=0", "num_parameters=0"]
    return [
        f"anklerehab exercise plan {plan['content_sha256'][:12]}: {title}",
        "inDegrees=no",
        *counts,
        f"anklerehab_version={__version__}",
        "DataType=double",
        "version=3",
        f"OpenSimVersion={opensim_version()}",
    ]


def sto_text(plan) -> str:
    """OpenSim storage v3 table of the coordinate values and speeds (radians), named by component
    path as OpenSim names the states of the exported model (biomech.opensim_export): it loads as a
    ``MocoTrajectory`` and through ``StatesTrajectory.createFromStatesTable`` as it is. The robot's
    columns are in a file of their own (``robot_sto_text``)."""
    names, q, qd = opensim_coordinates(plan)
    s = _side_suffix(plan)
    joints = [f"ankle_{s}", f"subtalar_{s}"]
    t = np.asarray(plan["trajectory"]["time_s"], float)
    cols = ["time"]
    cols += [f"/jointset/{j}/{c}/value" for j, c in zip(joints, names)]
    cols += [f"/jointset/{j}/{c}/speed" for j, c in zip(joints, names)]
    rows = np.column_stack([t, q, qd])
    return _table(_sto_header(plan, "coordinate states", 2 * len(names)), cols, rows)


def robot_sto_text(plan) -> str:
    """The same time grid with the actuator lengths and velocities (m, m/s), a storage v3 table."""
    tr = plan["trajectory"]
    cols = ["time"] + [f"/robot/{a}/length" for a in plan["actuator_names"]]
    cols += [f"/robot/{a}/speed" for a in plan["actuator_names"]]
    rows = np.column_stack([tr["time_s"], tr["actuator_lengths_m"], tr["actuator_velocities_m_s"]])
    return _table(_sto_header(plan, "robot actuators", None), cols, rows)


def _duration(t: float) -> dict:
    ns_total = int(round(t * 1e9))
    return {"sec": ns_total // 1_000_000_000, "nanosec": ns_total % 1_000_000_000}


def stroke_zero(plan) -> float:
    """The zero of the ``stroke`` positions (m): the retracted length every actuator reaches, the
    plan's ``limits.actuator_length_range_m[0]`` (= ``Platform.length_range[0]``, plans.ros2)."""
    rng = plan.get("limits", {}).get("actuator_length_range_m")
    if rng is None:
        raise AnkleRehabError("ros2 export: the plan records no actuator length range "
                              "(limits.actuator_length_range_m), so its stroke has no zero; use positions 'length'")
    return float(rng[0])


def ros2_trajectory(plan, joints: str = "actuators", joint_names=None, positions: str = "stroke") -> dict:
    """``trajectory_msgs/JointTrajectory`` as a dict.

    ``joints='actuators'``: the robot's prismatic joints, positions (m) and velocities (m/s) as
    ``positions='stroke'`` (``l - l_min``, the URDF's zero, :func:`stroke_zero`) or ``'length'``
    (absolute, thesis (3.3)); names the plan's ``actuator_names`` (= the URDF's) unless
    ``joint_names``. ``joints='ankle'``: the two ankle coordinates in OpenSim's convention
    (:func:`opensim_coordinates`: ``ankle_angle_<s> = -theta_a``, ``subtalar_angle_<s> = theta_s``, rad).
    """
    tr = plan["trajectory"]
    if joints == "actuators":
        check_convention(positions, "ros2 export: positions")
        names = list(plan["actuator_names"])
        pos, vel = np.asarray(tr["actuator_lengths_m"], float), np.asarray(tr["actuator_velocities_m_s"], float)
        if positions == "stroke":
            pos = pos - stroke_zero(plan)
    elif joints == "ankle":
        names, pos, vel = opensim_coordinates(plan)
    else:
        raise AnkleRehabError(f"ros2 export: joints = {joints!r}, allowed: {', '.join(JOINT_SETS)}")
    if joint_names is not None:
        names = list(check_joint_names(joint_names, "ros2 export: joint names", count=len(names)))
    points = [
        {"positions": [float(v) for v in p], "velocities": [float(v) for v in w], "accelerations": [],
         "effort": [], "time_from_start": _duration(t)}
        for p, w, t in zip(pos, vel, tr["time_s"])
    ]
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "joint_names": names, "points": points}


def ros2_header(plan, joints: str = "actuators", positions: str = "stroke") -> list[str]:
    """The comment lines above the message: what the positions are and where their zero is."""
    lines = [f"anklerehab {__version__} exercise plan {plan['content_sha256'][:12]}: trajectory_msgs/JointTrajectory",
             f"joints: {joints}; time_from_start from the plan's start, every {plan['control_period_s']:g} s"]
    if joints == "ankle":
        lines.append("positions: OpenSim coordinates (rad), velocities rad/s: ankle_angle = -theta_a "
                     "(dorsiflexion +), subtalar_angle = +theta_s (inversion +)")
    elif positions == "stroke":
        lines.append(f"positions: actuator stroke (m) = length - {stroke_zero(plan):.6f} m (the retracted length, "
                     f"zero of the URDF's prismatic joints: anklerehab robot urdf); velocities m/s")
    else:
        lines.append("positions: actuator length (m), U-joint to S-joint centre (thesis (3.3)); velocities m/s")
    return lines


def ros2_text(plan, joints: str = "actuators", joint_names=None, positions: str = "stroke") -> str:
    """The message as YAML (``ros2 topic pub`` / a parameter file read it), under a ``#`` header
    stating the joints, units and the zero of the positions."""
    body = yaml.safe_dump(ros2_trajectory(plan, joints, joint_names, positions), sort_keys=False,
                          default_flow_style=None, width=1000)
    return "".join(f"# {line}\n" for line in ros2_header(plan, joints, positions)) + body


def csv_text(plan) -> str:
    tr = plan["trajectory"]
    cols = ["time_s", "theta_a_rad", "theta_s_rad", "theta_a_dot_rad_s", "theta_s_dot_rad_s",
            "foot_euler_x_rad", "foot_euler_y_rad", "foot_euler_z_rad",
            "platform_euler_x_rad", "platform_euler_y_rad", "platform_euler_z_rad"]
    cols += [f"{a}_length_m" for a in plan["actuator_names"]]
    cols += [f"{a}_velocity_m_s" for a in plan["actuator_names"]]
    data = np.column_stack([tr["time_s"], tr["q_rad"], tr["qdot_rad_s"], tr["foot_euler_xyz_rad"],
                            tr["platform_euler_xyz_rad"], tr["actuator_lengths_m"], tr["actuator_velocities_m_s"]])
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(cols)
    for r in data:
        w.writerow([repr(float(v)) for v in r])
    return out.getvalue()


def export_plan(plan: Mapping, fmt: str, path, **ros2_options) -> Path:
    """Write ``plan`` in format ``fmt`` (mot, sto, ros2, csv) to ``path`` atomically; ``sto`` also
    writes the robot's columns to ``robot_sto_path(path)``. ``ros2_options``: ``joints``,
    ``joint_names``, ``positions`` of :func:`ros2_text` (ros2 only)."""
    makers = {"mot": mot_text, "sto": sto_text, "ros2": ros2_text, "csv": csv_text}
    if fmt not in makers:
        raise AnkleRehabError(f"export: format = {fmt!r}, allowed: {', '.join(FORMATS)}")
    if ros2_options and fmt != "ros2":
        raise AnkleRehabError(f"export: {', '.join(sorted(ros2_options))} apply to the ros2 format only, not {fmt!r}")
    text = makers[fmt](plan, **ros2_options)
    if fmt == "sto":  # the robot's columns beside it (OpenSim refuses columns that are not states)
        write_text_atomic(robot_sto_path(path), robot_sto_text(plan))
    write_text_atomic(path, text)
    return Path(path)


def read_table(path):
    """Independent reader of the .mot/.sto files written here: (header dict, column names, n x m)."""
    header = {}
    lines = Path(path).read_text().splitlines()
    k = 0
    while lines[k].strip() != "endheader":
        if "=" in lines[k]:
            key, val = lines[k].split("=", 1)
            header[key.strip()] = val.strip()
        k += 1
    cols = lines[k + 1].split("\t")
    data = np.array([[float(v) for v in ln.split("\t")] for ln in lines[k + 2:] if ln.strip()])
    return header, cols, data
