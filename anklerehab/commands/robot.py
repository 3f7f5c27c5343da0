"""``anklerehab robot ...``: inverse kinematics, workspace maps, the simulated robot (coupled plant)
and the model picture. Degrees on the command line, SI inside."""
from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from anklecore.errors import AnkleRehabError
from anklecore.io import check_output_dir, check_output_file, output_folder
from anklerehab.commands.checks import ANGLE_DEG, Number


def _emit(data) -> None:
    from anklerehab.output import emit_json

    emit_json(data)


_geometry_option = click.option(
    "--platform-file", "platform_file", type=click.Path(dir_okay=False), default=None,
    help="Platform data file (default: data/platform.yaml).")


@click.group("robot")
def robot_group() -> None:
    """The 4-link U-P-S ankle rehabilitation platform (thesis Ch 3, Ch 8)."""


@robot_group.command("ik")
@click.option("--x", "x_deg", type=ANGLE_DEG, default=0.0, show_default=True, help="X Euler angle (deg), + plantarflexion.")
@click.option("--y", "y_deg", type=ANGLE_DEG, default=0.0, show_default=True, help="Y Euler angle (deg), + inversion.")
@click.option("--z", "z_deg", type=ANGLE_DEG, default=0.0, show_default=True, help="Z Euler angle (deg), + abduction.")
@click.option("--passive/--no-passive", default=True, show_default=True, help="Also check the passive joint limits.")
@_geometry_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def ik_command(x_deg, y_deg, z_deg, passive, platform_file, as_json):
    """Actuator lengths and Jacobian at XYZ Euler angles about the centre of rotation.

    The Jacobian maps Euler-angle rates to actuator velocities (l_dot = J theta_dot, m/rad; 4 rows,
    one per actuator). Outside the workspace, past a stroke limit or at a singular pose: error, exit 2.
    """
    from robot_interface.platform import default_platform

    for name, v in (("--x", x_deg), ("--y", y_deg), ("--z", z_deg)):
        if not math.isfinite(v):
            raise AnkleRehabError(f"{name} = {v}: must be a finite angle in degrees")
    platform = default_platform(platform_file)
    data = platform.data
    theta = np.radians([x_deg, y_deg, z_deg])
    rep = platform.check_pose(theta, passive=passive)
    out = {
        "theta_deg": [x_deg, y_deg, z_deg],
        "lengths_m": rep.lengths.tolist(),
        "jacobian": rep.jacobian.tolist(),
        "jacobian_convention": "l_dot = J theta_dot (Euler-angle rates, XYZ intrinsic), m/rad, rows = actuators",
        "condition": rep.condition,
        "platform_file": data.path,
    }
    if as_json:
        _emit(out)
        return
    click.echo(f"pose (deg): x={x_deg:g} y={y_deg:g} z={z_deg:g}   cond(J) = {rep.condition:.3f}")
    for i, (li, row) in enumerate(zip(rep.lengths, rep.jacobian), start=1):
        click.echo(f"  actuator {i}: l = {li:.5f} m   J = [{row[0]: .5f} {row[1]: .5f} {row[2]: .5f}] m/rad")


@robot_group.command("workspace")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Folder for the maps (PNG).")
@click.option("--variation/--no-variation", default=True, show_default=True,
              help="Common workspace over the ankle-centre variation cube (Sec. 3.3.3) or the nominal centre only.")
@click.option("--passive/--no-passive", default=None, help="Apply passive joint limits (default: data file).")
@click.option("--force-max", type=float, default=None, help="Actuator force limit (N) for the moment capacity (default: data file).")
@_geometry_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def workspace_command(out_dir, variation, passive, force_max, platform_file, as_json):
    """Workspace limits (Table 3.6), moment capacity and the workspace / condition-number maps."""
    from robot_interface import platform_analysis as pa
    from robot_interface.platform import default_platform

    if force_max is not None and not (math.isfinite(force_max) and force_max > 0):
        raise AnkleRehabError(f"--force-max = {force_max}: must be a positive force in N")
    check_output_dir(out_dir)
    platform = default_platform(platform_file)
    data = platform.data
    s = data.analysis
    centres = pa.centre_variations(platform, s, half_width=None if variation else 0.0)
    passive = s.passive_joint_limits if passive is None else passive
    limits = pa.motion_limits(platform, settings=s, centres=centres, passive=passive)
    cap = pa.moment_capacity(platform, limits, force_max=force_max, settings=s, centres=centres, passive=passive)
    f_peak, _ = pa.load_case_forces(platform)
    out = Path(out_dir)
    with output_folder(out):
        maps = _plot_maps(platform, s, centres, passive, limits, out)
    result = {
        "limits_deg": {k: [math.degrees(v[0]), math.degrees(v[1])] for k, v in limits.items()},
        "moment_capacity_Nm": cap,
        "moment_capacity_force_max_N": platform.geometry.force_max if force_max is None else force_max,
        "table_a1_peak_force_N": f_peak,
        "centre_variations": int(len(centres)),
        "passive_joint_limits": bool(passive),
        "maps": [str(p) for p in maps],
        "platform_file": data.path,
    }
    if as_json:
        _emit(result)
        return
    for k, (lo, hi) in result["limits_deg"].items():
        click.echo(f"{k}: [{lo:.1f}, {hi:.1f}] deg   moment capacity {cap[k]:.1f} Nm")
    click.echo(f"peak actuator force over Table A.1: {f_peak:.0f} N")
    for p in maps:
        click.echo(f"wrote {p}")


def _plot_maps(platform, settings, centres, passive, limits, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from anklecore.io import save_figure_atomic
    from robot_interface import platform_analysis as pa

    written = []
    label = {"x": "X: plantarflexion (+) / dorsiflexion (-) [deg]",
             "y": "Y: inversion (+) / eversion (-) [deg]",
             "z": "Z: abduction (+) / adduction (-) [deg]"}
    slices = [(("x", "y"), 0.0, "workspace_xy_z0.png"), (("x", "z"), 0.0, "workspace_xz_y0.png"),
              (("y", "z"), 0.0, "workspace_yz_x0.png")]
    what = "common workspace over %d centres of rotation" % len(centres) if len(centres) > 1 else "workspace, nominal centre"
    for axes, fixed, name in slices:
        step = settings.grid_step_xy if "z" not in axes else settings.grid_step_z
        m = pa.workspace_slice(platform, axes, fixed, settings=settings, step=step, centres=centres, passive=passive)
        A, B = np.degrees(m.a), np.degrees(m.b)
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
        code = m.feasible.astype(int) + m.connected.astype(int)
        cmap = ListedColormap(["#f2f2f2", "#f4c48a", "#3b7dd8"])
        ax1.pcolormesh(A, B, code.T, cmap=cmap, vmin=-0.5, vmax=2.5, shading="nearest")
        ax1.set_title(f"Reachable orientations, {m.fixed[0].upper()} = {math.degrees(m.fixed[1]):g} deg\n"
                      f"{what}\nblue: connected to neutral, orange: other; dashed: motion limits", fontsize=10)
        ia, ib = axes
        for k, ax_name, horizontal in ((ia, ia, False), (ib, ib, True)):
            lo, hi = np.degrees(limits[k])
            for v in (lo, hi):
                (ax1.axhline if horizontal else ax1.axvline)(v, color="k", lw=0.8, ls="--")
        ax1.plot([0], [0], "k+", ms=10)
        logc = np.log10(np.clip(m.condition, 1.0, 1000.0))      # thesis plots: log10, saturated at 1000
        pc = ax2.pcolormesh(A, B, logc.T, cmap="viridis", vmin=0, vmax=3, shading="nearest")
        ax2.contour(A, B, m.connected.T.astype(float), levels=[0.5], colors="w", linewidths=1.2)
        ax2.contour(A, B, m.condition.T, levels=[50.0], colors="r", linewidths=1.0)
        ax2.set_title("log10 cond(J), largest over the centres\nred: cond = 50 (low manipulability); white: workspace", fontsize=10)
        fig.colorbar(pc, ax=ax2, label="log10 condition number")
        for ax in (ax1, ax2):
            ax.set_xlabel(label[ia])
            ax.set_ylabel(label[ib])
            if "z" not in axes:
                ax.set_aspect("equal")
        path = out / name
        save_figure_atomic(fig, path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


@robot_group.command("urdf")
@click.option("--out", "out_file", type=click.Path(dir_okay=False), required=True, help="URDF file to write (e.g. robot.urdf).")
@click.option("--joint-names", default=None,
              help="Comma-separated names of the prismatic joints, one per actuator (default actuator_1..4, "
                   "the names of `export --format ros2`).")
@click.option("--positions", type=click.Choice(["stroke", "length"]), default="stroke", show_default=True,
              help="What the prismatic joints measure: stroke from the retracted length, or absolute length (m); "
                   "as `export --format ros2 --positions`.")
@_geometry_option
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def urdf_command(out_file, joint_names, positions, platform_file, as_json):
    """A URDF of the platform for ROS 2 (docs/ros2.rst).

    Its prismatic joints carry the exported joint names and the actuators' limits (stroke, top
    speed, force), so a joint_trajectory_controller configured from it takes
    `anklerehab export PLAN --format ros2` as it is. The closed chain is written as a tree: each
    actuator its own U-P chain, the end effector on the spherical joint about the centre of
    rotation; the S-joint closures are stated in the file.
    """
    from anklecore.io import write_text_atomic
    from plans.ros2 import parse_joint_names
    from robot_interface.platform import default_platform
    from robot_interface.urdf import prismatic_limits, prismatic_zero, urdf_text

    names = parse_joint_names(joint_names, "--joint-names") if joint_names is not None else None
    check_output_file(out_file, "URDF file (--out)")
    platform = default_platform(platform_file)
    if names is not None and len(names) != platform.n_links:
        raise AnkleRehabError(f"--joint-names: {len(names)} names given ({', '.join(names)}), expected "
                              f"{platform.n_links} (one per actuator of {Path(platform.data.path).name})")
    text = urdf_text(platform, names, positions)
    write_text_atomic(out_file, text)
    lower, upper = prismatic_limits(platform, positions)
    g = platform.geometry
    result = {"out": str(out_file), "joint_names": list(names or platform.names), "positions": positions,
              "zero_length_m": prismatic_zero(platform, positions), "lower_m": lower, "upper_m": upper,
              "velocity_m_s": g.speed_max, "effort_N": g.force_max, "platform_file": platform.data.path}
    if as_json:
        _emit(result)
        return
    click.echo(f"wrote {out_file}: prismatic joints {', '.join(result['joint_names'])}, {positions} in "
               f"[{lower:.4f}, {upper:.4f}] m, {g.speed_max:g} m/s, {g.force_max:g} N")


# ------------------------------------------------------------------------------------------------
# robot simulate: the coupled foot + platform plant (robot_interface.plant) under a joint-space PD on
# the actuators, holding neutral and then following a slow sinusoid
# ------------------------------------------------------------------------------------------------
def run_simulation(duration: float, out_dir: Path, hold: float = 1.0, period: float = 4.0,
                   amplitude_deg=(15.0, 8.0, 0.0), offset_mm=(0.0, 0.0, 0.0), k_p: float = 2.0e5,
                   control_period: float = 1e-3) -> dict:
    from anklecore.io import write_json_atomic
    from robot_interface.plant import CoupledPlant, JointSpacePD, PlantConfig, hold_then_sinusoid

    if not (math.isfinite(duration) and 0 < duration <= 120):
        raise AnkleRehabError(f"--duration = {duration}: allowed (0, 120] s")
    if not all(math.isfinite(v) and abs(v) <= 50.0 for v in offset_mm):
        raise AnkleRehabError(f"--offset-mm = {tuple(offset_mm)}: each within [-50, 50] mm")
    check_output_dir(out_dir)
    plant = CoupledPlant(PlantConfig(ankle_offset_m=tuple(np.asarray(offset_mm, float) / 1000.0)))
    theta_d = hold_then_sinusoid(hold=hold, amplitude_deg=amplitude_deg, period=period)
    controller = JointSpacePD(plant, theta_d, k_p=k_p)
    log = plant.simulate(controller, duration, control_period)
    desired = np.array([theta_d(t) for t in log.time])
    err = log.ee_euler_xyz - desired
    l_des = np.array([controller.desired_lengths(t) for t in log.time])
    with output_folder(out_dir):
        return _simulation_outputs(log, desired, l_des, err, control_period, offset_mm, out_dir)


def _simulation_outputs(log, desired, l_des, err, control_period, offset_mm, out_dir: Path) -> dict:
    from anklecore.io import write_json_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    plots = _plots(log, desired, l_des, out_dir)
    summary = {
        "duration_s": float(log.time[-1]),
        "control_period_s": control_period,
        "rms_tracking_error_deg": {a: float(np.rad2deg(np.sqrt(np.mean(err[:, i] ** 2)))) for i, a in enumerate("xyz")},
        "max_tracking_error_deg": {a: float(np.rad2deg(np.max(np.abs(err[:, i])))) for i, a in enumerate("xyz")},
        "rms_actuator_length_error_mm": float(1000 * np.sqrt(np.mean((l_des - log.actuator_length) ** 2))),
        "peak_actuator_force_N": float(np.max(np.abs(log.force_command))),
        "peak_load_cell_force_N": float(np.max(np.abs(log.load_cell_force))),
        "peak_ligament_tension_N": float(np.max(log.ligament_tension)),
        "peak_ligament": log.ligament_names[int(np.argmax(np.max(log.ligament_tension, axis=0)))],
        "peak_interaction_moment_Nm": float(np.max(np.linalg.norm(log.interaction_wrench[:, 3:], axis=1))),
        "safety_events": log.safety_events,
        "stopped": bool(log.stopped),
        "ankle_offset_mm": list(map(float, offset_mm)),
        "plots": [str(p) for p in plots],
    }
    write_json_atomic(out_dir / "summary.json", summary)
    summary["summary_file"] = str(out_dir / "summary.json")
    return summary


def _plots(log, desired, l_des, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from anklecore.io import save_figure_atomic

    t = log.time
    paths = []
    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (ax, name) in enumerate(zip(axs, ("X (+ plantarflexion)", "Y (+ inversion)", "Z (+ abduction)"))):
        ax.plot(t, np.rad2deg(desired[:, i]), "k--", lw=1, label="desired")
        ax.plot(t, np.rad2deg(log.ee_euler_xyz[:, i]), lw=1.5, label="end effector")
        ax.plot(t, np.rad2deg(log.foot_euler_xyz[:, i]), lw=1, label="foot")
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper left", fontsize=8)
    axs[-1].set_xlabel("time [s]")
    fig.suptitle("Coupled plant under joint-space PD: XYZ Euler angles")
    fig.tight_layout()
    paths.append(out / "euler_angles.png")
    save_figure_atomic(fig, paths[-1], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i in range(4):
        axs[0].plot(t, 1000 * log.actuator_length[:, i], label=f"actuator {i + 1}")
        axs[0].plot(t, 1000 * l_des[:, i], "k:", lw=0.8)
        axs[1].plot(t, log.force_command[:, i], label=f"command {i + 1}")
        axs[1].plot(t, log.load_cell_force[:, i], "--", lw=0.8, color=axs[1].lines[-1].get_color())
    axs[0].set_ylabel("length [mm]")
    axs[1].set_ylabel("force [N]\n(solid cmd, dashed load cell)")
    axs[0].legend(fontsize=7, ncol=4)
    for k, name in enumerate(log.ligament_names):
        if np.max(log.ligament_tension[:, k]) > 1.0:
            axs[2].plot(t, log.ligament_tension[:, k], lw=1, label=name)
    axs[2].set_ylabel("ligament tension [N]")
    axs[2].legend(fontsize=7, ncol=4)
    axs[-1].set_xlabel("time [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.suptitle("Actuators, load cells and ligaments")
    fig.tight_layout()
    paths.append(out / "actuators_ligaments.png")
    save_figure_atomic(fig, paths[-1], dpi=110)
    plt.close(fig)
    return paths


@robot_group.command("simulate")
@click.option("--duration", type=float, default=5.0, show_default=True, help="Simulated time (s).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="robot_simulation", show_default=True,
              help="Output directory for plots and summary.json.")
@click.option("--hold", type=float, default=1.0, show_default=True, help="Time holding neutral before the sinusoid (s).")
@click.option("--period", type=float, default=4.0, show_default=True, help="Sinusoid period (s).")
@click.option("--amplitude", "amplitude_deg", type=(float, float, float), default=(15.0, 8.0, 0.0), show_default=True,
              help="Sinusoid amplitudes of the XYZ Euler angles (deg).")
@click.option("--offset-mm", type=(float, float, float), default=(0.0, 0.0, 0.0), show_default=True,
              help="Ankle centre minus the robot's nominal centre of rotation (mm).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
def simulate_command(duration, out_dir, hold, period, amplitude_deg, offset_mm, as_json):
    """Coupled foot + platform plant under a joint-space PD: hold neutral, then a slow sinusoid."""
    for name, v, lo, hi in (("--hold", hold, 0.0, 60.0), ("--period", period, 0.5, 60.0)):
        if not (math.isfinite(v) and lo <= v <= hi):
            raise AnkleRehabError(f"{name} = {v}: allowed [{lo:g}, {hi:g}] s")
    if not all(math.isfinite(a) and abs(a) <= 30.0 for a in amplitude_deg):
        raise AnkleRehabError(f"--amplitude = {amplitude_deg}: each within [-30, 30] deg")
    summary = run_simulation(duration, Path(out_dir), hold=hold, period=period, amplitude_deg=amplitude_deg,
                             offset_mm=offset_mm)
    if as_json:
        from anklerehab.output import emit_json

        emit_json(summary)
        return
    click.echo(f"rms tracking error [deg]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["rms_tracking_error_deg"].items()))
    click.echo(f"peak actuator force {summary['peak_actuator_force_N']:.0f} N, peak ligament tension "
               f"{summary['peak_ligament_tension_N']:.1f} N ({summary['peak_ligament']})")
    click.echo(f"safety events: {len(summary['safety_events'])}")
    for p in summary["plots"]:
        click.echo(f"wrote {p}")


# ------------------------------------------------------------------------------------------------
# the model picture (docs/model.png)
# ------------------------------------------------------------------------------------------------
def _clip_polyline_top(pts: np.ndarray, z_max: float) -> np.ndarray:
    """The part of a polyline (display coordinates) below z_max, cut where it crosses z_max."""
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        if a[2] <= z_max and b[2] <= z_max:
            out += [a, b]
        elif (a[2] - z_max) * (b[2] - z_max) < 0:
            c = a + (b - a) * (z_max - a[2]) / (b[2] - a[2])
            out += [a, c] if a[2] <= z_max else [c, b]
    return np.array(out) if out else pts[:0]


def render_model_picture(path, side: str = "right") -> Path:
    """Bones (myo-sim meshes), ligament and muscle paths, joint axes and the 4-link platform at the
    neutral pose, headless matplotlib 3D; left: whole robot, right: close-up of the ankle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from anklecore.io import save_figure_atomic
    from biomech.model import build_default_model
    from geometry.anatomy import load_default_anatomy
    from robot_interface.platform import default_platform

    model = build_default_model(side=side)
    anatomy = load_default_anatomy(side=side, knee_angle=model.constants.knee_angle)
    data = default_platform().data
    g = data.geometry
    B = np.asarray(g.base_points) - np.asarray(g.centre)  # robot frame -> G (nominal centre)
    P = np.asarray(g.platform_points) - np.asarray(g.centre)

    def up(p):  # G (z inferior) -> display coordinates (z up)
        p = np.atleast_2d(np.asarray(p, float))
        return np.c_[p[:, 0], p[:, 1], -p[:, 2]]

    bone_color = {"tibia": (0.86, 0.83, 0.74), "fibula": (0.86, 0.83, 0.74), "talus": (0.88, 0.68, 0.45),
                  "foot": (0.93, 0.89, 0.80), "toes": (0.93, 0.89, 0.80)}
    fig = plt.figure(figsize=(15, 8))
    views = [(fig.add_subplot(1, 2, 1, projection="3d"), "whole", 0.16), (fig.add_subplot(1, 2, 2, projection="3d"), "ankle", 0.10)]
    for ax, view, cut in views:
        for bone, color in bone_color.items():
            mesh = anatomy.mesh_G(bone)
            tris = up(np.asarray(mesh.vertices))[np.asarray(mesh.faces)]
            tris = tris[np.all(tris[:, :, 2] < cut, axis=1)]  # shank cut above the ankle
            ax.add_collection3d(Poly3DCollection(tris, facecolor=color, edgecolor=(0.35, 0.35, 0.35, 0.12),
                                                 linewidths=0.1, alpha=0.45 if view == "ankle" else 0.6))
        for pth in model.paths:
            pts = up(pth.points_G0)
            if view == "ankle":
                pts = _clip_polyline_top(pts, 0.065)  # 3-D lines are not clipped by matplotlib
            if pth.kind == "ligament":
                ax.plot(*pts.T, color="crimson", lw=3.0 if view == "ankle" else 2.0, zorder=10)
            else:
                ax.plot(*pts.T, color="royalblue", lw=1.0, alpha=0.8)
        for pt, axis, color in ((model.axes.point_ankle_G, model.axes.axis_ankle_G, "darkorange"),
                                (model.axes.point_subtalar_G, model.axes.axis_subtalar_G, "purple")):
            ax.plot(*up(np.vstack([pt - 0.045 * axis, pt + 0.045 * axis])).T, color=color, lw=2.0, ls="--")
        ax.scatter(*up(model.x_E0).T, color="green", s=80, marker="*")
        if view == "whole":
            for i in range(len(B)):
                seg = up(np.vstack([B[i], P[i]]))
                ax.plot(*seg.T, color="dimgray", lw=5, solid_capstyle="round")
                ax.text(*seg[0], f"  {i + 1}", fontsize=10)
            order = [0, 2, 3, 1]  # around the polygon
            ax.add_collection3d(Poly3DCollection([up(P[order])], facecolor=(0.3, 0.5, 0.8, 0.3), edgecolor="navy"))
            ax.add_collection3d(Poly3DCollection([up(B[order])], facecolor=(0.5, 0.5, 0.5, 0.12), edgecolor="gray"))
            ax.scatter(*up(B).T, color="k", s=25)
            ax.scatter(*up(P).T, color="navy", s=25)
            ax.set_xlim(-0.18, 0.18), ax.set_ylim(-0.15, 0.21), ax.set_zlim(-0.08, 0.40)
            ax.set_box_aspect((0.36, 0.36, 0.48))
            ax.view_init(elev=12, azim=-58)
            ax.set_title("4-link U-P-S platform (Table 3.5) with the foot strapped to the end effector", fontsize=11)
        else:
            ax.set_xlim(-0.07, 0.07), ax.set_ylim(-0.07, 0.13), ax.set_zlim(-0.07, 0.07)
            ax.set_zlabel("up [m]")
            ax.set_box_aspect((0.14, 0.20, 0.14))
            ax.view_init(elev=18, azim=-35)
            ax.set_title("Bones, ligaments, muscle-tendon paths and joint axes (G frame, neutral)", fontsize=11)
        ax.set_xlabel("x medial [m]"), ax.set_ylabel("y anterior [m]"), ax.set_zlabel("up = -z_G [m]")
    handles = [Line2D([], [], color="crimson", lw=3, label=f"ligaments ({model.n_lig})"),
               Line2D([], [], color="royalblue", lw=1, label=f"muscle-tendon paths ({model.n_mus})"),
               Line2D([], [], color="dimgray", lw=5, label="actuated links"),
               Line2D([], [], color="darkorange", ls="--", lw=2, label="ankle axis"),
               Line2D([], [], color="purple", ls="--", lw=2, label="subtalar axis"),
               Line2D([], [], color="green", marker="*", ls="", ms=10, label="interaction point x_E")]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=10, frameon=False)
    fig.suptitle(f"anklerehab model ({side} foot): myo-sim bone meshes, attachment data and the platform", fontsize=13)
    fig.subplots_adjust(left=0.0, right=1.0, top=0.92, bottom=0.06, wspace=0.0)
    path = Path(path)
    save_figure_atomic(fig, path, dpi=100)
    plt.close(fig)
    return path


@robot_group.command("picture")
@click.option("--out", "out_file", type=click.Path(dir_okay=False), default="docs/model.png", show_default=True)
@click.option("--side", type=click.Choice(["right", "left"]), default="right", show_default=True)
def picture_command(out_file, side):
    """Render the model picture (bones, ligament lines, platform and links) as PNG."""
    from matplotlib.figure import Figure

    formats = Figure().canvas.get_supported_filetypes()
    suffix = Path(out_file).suffix.lstrip(".").lower()
    if suffix not in formats:
        raise AnkleRehabError(f"--out = {out_file!r}: the picture's format comes from the suffix "
                              f"{'.' + suffix if suffix else '(none)'}; allowed {', '.join('.' + f for f in sorted(formats))}")
    check_output_file(out_file, "picture (--out)")
    click.echo(f"wrote {render_model_picture(out_file, side)}")


def register(group) -> None:
    from anklerehab.commands import robot_serve

    robot_serve.register(robot_group)
    group.add_command(robot_group)
