"""``anklerehab robot ...`` commands. ``robot_group`` is module level so that other modules can add
commands to it (``robot_group.add_command(...)``). Degrees on the command line, SI inside."""
from __future__ import annotations

import math
from pathlib import Path

import click
import numpy as np

from anklerehab.errors import AnkleRehabError


def _emit(data) -> None:
    from anklerehab.cli import emit_json

    emit_json(data)


_geometry_option = click.option(
    "--platform-file", "platform_file", type=click.Path(dir_okay=False), default=None,
    help="Platform data file (default: data/platform.yaml).")


@click.group("robot")
def robot_group() -> None:
    """The 4-link U-P-S ankle rehabilitation platform (thesis Ch 3, Ch 8)."""


@robot_group.command("ik")
@click.option("--x", "x_deg", type=float, default=0.0, show_default=True, help="X Euler angle (deg), + plantarflexion.")
@click.option("--y", "y_deg", type=float, default=0.0, show_default=True, help="Y Euler angle (deg), + inversion.")
@click.option("--z", "z_deg", type=float, default=0.0, show_default=True, help="Z Euler angle (deg), + abduction.")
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
    data, platform = default_platform(platform_file)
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

    data, platform = default_platform(platform_file)
    s = data.analysis
    if force_max is not None and not (math.isfinite(force_max) and force_max > 0):
        raise AnkleRehabError(f"--force-max = {force_max}: must be a positive force in N")
    centres = pa.centre_variations(platform, s, half_width=None if variation else 0.0)
    passive = s.passive_joint_limits if passive is None else passive
    limits = pa.motion_limits(platform, settings=s, centres=centres, passive=passive)
    cap = pa.moment_capacity(platform, limits, force_max=force_max, settings=s, centres=centres, passive=passive)
    f_peak, _ = pa.load_case_forces(platform)
    out = Path(out_dir)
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

    from anklerehab.io import save_figure_atomic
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


def register(group) -> None:
    group.add_command(robot_group)
