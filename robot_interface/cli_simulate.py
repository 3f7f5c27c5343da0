"""``anklerehab robot simulate``: the coupled foot + platform plant (robot_interface.plant) under a
joint-space PD on the actuators, holding neutral and then following a slow sinusoid. Writes plots
(PNG) and a JSON summary to --out; with --json prints the summary as one JSON object."""
from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from anklerehab.errors import AnkleRehabError
from robot_interface.cli import robot_group


def run_simulation(duration: float, out_dir: Path, hold: float = 1.0, period: float = 4.0,
                   amplitude_deg=(15.0, 8.0, 0.0), offset_mm=(0.0, 0.0, 0.0), k_p: float = 2.0e5,
                   control_period: float = 1e-3) -> dict:
    from anklerehab.io import write_json_atomic
    from robot_interface.plant import CoupledPlant, JointSpacePD, PlantConfig, hold_then_sinusoid

    if not (math.isfinite(duration) and 0 < duration <= 120):
        raise AnkleRehabError(f"--duration = {duration}: allowed (0, 120] s")
    plant = CoupledPlant(PlantConfig(ankle_offset_m=tuple(np.asarray(offset_mm, float) / 1000.0)))
    theta_d = hold_then_sinusoid(hold=hold, amplitude_deg=amplitude_deg, period=period)
    controller = JointSpacePD(plant, theta_d, k_p=k_p)
    log = plant.simulate(controller, duration, control_period)
    desired = np.array([theta_d(t) for t in log.time])
    err = log.ee_euler_xyz - desired
    l_des = np.array([controller.desired_lengths(t) for t in log.time])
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

    from anklerehab.io import save_figure_atomic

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


@click.command("simulate")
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
        from anklerehab.cli import emit_json

        emit_json(summary)
        return
    click.echo(f"rms tracking error [deg]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["rms_tracking_error_deg"].items()))
    click.echo(f"peak actuator force {summary['peak_actuator_force_N']:.0f} N, peak ligament tension "
               f"{summary['peak_ligament_tension_N']:.1f} N ({summary['peak_ligament']})")
    click.echo(f"safety events: {len(summary['safety_events'])}")
    for p in summary["plots"]:
        click.echo(f"wrote {p}")


if "simulate" not in robot_group.commands:
    robot_group.add_command(simulate_command)


def register(group) -> None:
    """No-op registrar for anklerehab.cli.COMMAND_MODULES: the command is attached to robot_group on import."""
    if "simulate" not in robot_group.commands:
        robot_group.add_command(simulate_command)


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

    from anklerehab.io import save_figure_atomic
    from biomech.model import build_default_model
    from geometry.anatomy import load_default_anatomy
    from robot_interface.platform import default_platform

    model = build_default_model(side=side)
    anatomy = load_default_anatomy(side=side, knee_angle=model.constants.knee_angle)
    data, _ = default_platform()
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


@click.command("picture")
@click.option("--out", "out_file", type=click.Path(dir_okay=False), default="docs/model.png", show_default=True)
@click.option("--side", type=click.Choice(["right", "left"]), default="right", show_default=True)
def picture_command(out_file, side):
    """Render the model picture (bones, ligament lines, platform and links) as PNG."""
    click.echo(f"wrote {render_model_picture(out_file, side)}")


if "picture" not in robot_group.commands:
    robot_group.add_command(picture_command)
