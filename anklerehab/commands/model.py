"""CLI commands of the ankle-foot model: model info, lengths, wrench, passive, simulate."""
from __future__ import annotations

import csv
import io
import textwrap
from pathlib import Path

import click
import numpy as np

from anklerehab.commands.checks import ANGLE_DEG, Number
from anklerehab.commands.model_options import model_from_options, model_options
from anklerehab.output import emit_json
from anklecore.errors import AnkleRehabError, require_finite
from anklecore.io import check_output_dir, output_folder, save_figure_atomic, write_text_atomic


def _model(side: str = "right", gravity: bool = True, knee_deg: float | None = None, model_file=None):
    """The command's model (``--knee``, ``--model``: anklerehab.commands.model_options)."""
    return model_from_options(side, knee_deg, model_file, **({} if gravity else {"gravity_G": (0.0, 0.0, 0.0)}))


def pose_from_degrees(model, ankle_deg: float, subtalar_deg: float) -> np.ndarray:
    q = np.deg2rad([require_finite("--ankle", ankle_deg, unit=" deg"), require_finite("--subtalar", subtalar_deg, unit=" deg")])
    return model.check_pose(q, "--ankle/--subtalar")


side_option = click.option("--side", type=click.Choice(["right", "left"]), default="right", show_default=True,
                           help="Which foot; the left one is the mirrored right one.")
pose_options = [
    click.option("--ankle", "ankle_deg", type=ANGLE_DEG, required=True, help="theta_a in degrees (+ = plantarflexion)."),
    click.option("--subtalar", "subtalar_deg", type=ANGLE_DEG, required=True, help="theta_s in degrees (+ = inversion)."),
]


def with_pose(func):
    for option in reversed(pose_options):
        func = option(func)
    return func


def model_summary(model, model_file=None) -> dict:
    """Bodies, joints, elements and mesh statistics of a model, as plain data.

    The model's values are listed under the keys a model file sets (biomech.parameters), each as
    ``{value, unit, source}``: the model-wide ones (``knee_deg``, ``ligament_force_cap_N``, ...) at the
    top (``knee_deg``: the knee angle in use), the elements' under ``ligaments.NAME`` and ``muscles.NAME``;
    ``model_file``: the model file the model was built with (None: the default data). Everything else here (bodies,
    joints, neutral lengths, meshes) follows from the anatomy and cannot be set."""
    from geometry.anatomy import load_default_anatomy

    anatomy = model.anatomy or load_default_anatomy(side=model.side, knee_angle=float(np.deg2rad(model.param("knee_deg"))))
    meshes = {}
    for name, bone in anatomy.bones.items():
        mesh = bone.mesh
        meshes[name] = {"body": bone.body, "vertices": int(len(mesh.vertices)), "faces": int(len(mesh.faces)),
                        "watertight": bool(mesh.is_watertight),
                        "extent_m": [float(v) for v in mesh.extents]}
    lengths_lig, lengths_mus = (np.asarray(v).ravel() for v in model.f_lengths([0.0, 0.0], model.p_nominal))
    values = model.parameters.nested()
    settable = [k for k in values if k not in ("ligaments", "muscles")] + ["ligaments.NAME.FIELD", "muscles.NAME.FIELD"]
    return {
        "side": model.side,
        "model_file": None if model_file is None else str(model_file),
        "frame": "G: origin at the ankle joint centre, x medial, y anterior, z inferior (SI units)",
        "model_file_keys": "a YAML model file sets any of these keys (same nesting): " + ", ".join(settable),
        **values,
        "bodies": {
            "shank": {"bones": ["tibia", "fibula"], "fixed": True},
            "talus": {"bones": ["talus"], "mass_kg": 0.0},
            "foot": {"bones": ["foot", "toes"], "mass_kg": model.foot_mass,
                     "com_m": model.foot_com_G0.tolist(), "inertia_com_kgm2": model.foot_inertia_G0.tolist()},
        },
        "joints": {
            "ankle": {"position_m": model.axes.point_ankle_G.tolist(), "axis": model.axes.axis_ankle_G.tolist(),
                      "positive": "plantarflexion", "range_deg": np.rad2deg([model.q_lower[0], model.q_upper[0]]).tolist()},
            "subtalar": {"position_m": model.axes.point_subtalar_G.tolist(), "axis": model.axes.axis_subtalar_G.tolist(),
                         "positive": "inversion", "range_deg": np.rad2deg([model.q_lower[1], model.q_upper[1]]).tolist()},
        },
        "interaction_point_m": model.x_E0.tolist(),
        "neutral_length_m": {"ligaments": dict(zip(model.ligament_names, lengths_lig.tolist())),
                             "muscles": dict(zip(model.muscle_names, lengths_mus.tolist()))},
        "meshes": meshes,
        "parameters": len(model.param_names),
        "model_data_sha256": model.data_hash,
    }


def lengths_at(model, q) -> dict:
    L_lig, L_mus = (np.asarray(v).ravel() for v in model.f_lengths(q, model.p_nominal))
    R_lig, R_mus = (np.asarray(v) for v in model.f_moment_arms(q, model.p_nominal))
    return {
        "ligaments": {n: {"length_m": float(L_lig[i]), "moment_arm_m": R_lig[i].tolist()} for i, n in enumerate(model.ligament_names)},
        "muscles": {n: {"length_m": float(L_mus[i]), "moment_arm_m": R_mus[i].tolist()} for i, n in enumerate(model.muscle_names)},
    }


def wrench_at(model, q) -> dict:
    static = model.static(q)
    return {
        "pose_deg": {"ankle": float(np.rad2deg(q[0])), "subtalar": float(np.rad2deg(q[1]))},
        "wrench": static["wrench"],
        "frame": "G (x medial, y anterior, z inferior); force in N on the foot, moment in N m about the interaction point",
        "interaction_point_m": np.asarray(model.f_interaction_point(q)).ravel().tolist(),
        "ligament_tension_N": static["ligament_tension_N"],
        "muscle_force_N": static["muscle_force_N"],
        "reaction_moment_Nm": static["reaction_moment_Nm"],
    }


def write_passive_outputs(model, result: dict, out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from biomech.simulate import angle_at_moments

    out.mkdir(parents=True, exist_ok=True)
    label = "X (plantarflexion +)" if result["direction"] == "flexion" else "Y (inversion +)"
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["moment_Nm", "angle_deg"])
    for m, a in zip(result["moment_Nm"], result["angle_rad"]):
        writer.writerow([f"{m:.6g}", f"{np.rad2deg(a):.6g}"])
    write_text_atomic(out / "moment_angle.csv", buffer.getvalue())
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.plot(np.rad2deg(result["angle_rad"]), result["moment_Nm"], lw=2)
    ax.axhline(0, color="0.7", lw=0.8)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel(f"foot {label} Euler angle [deg]")
    ax.set_ylabel("external moment [N m]")
    names = ("dorsiflexion", "plantarflexion") if result["direction"] == "flexion" else ("eversion", "inversion")
    ax.set_title(f"Passive moment-angle, {result['direction']} (cf. thesis Fig 6.1)\n"
                 f"left: {names[0]}, right: {names[1]}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, out / f"passive_{result['direction']}.png", dpi=120)
    plt.close(fig)
    return {
        "direction": result["direction"],
        "angle_deg_at_moment": angle_at_moments(result),
        "rest_pose_deg": np.rad2deg(result["rest_pose_rad"]).tolist(),
        "range_deg": [float(np.rad2deg(result["angle_rad"].min())), float(np.rad2deg(result["angle_rad"].max()))],
        "files": [str(out / "moment_angle.csv"), str(out / f"passive_{result['direction']}.png")],
    }


def write_simulation_outputs(model, traj, muscles, out: Path, stem: str = "simulation") -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    euler_deg = np.rad2deg(traj.euler_xyz)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["time_s", "euler_x_deg", "euler_y_deg", "euler_z_deg", "theta_a_deg", "theta_s_deg"])
    for t, e, s in zip(traj.time, euler_deg, traj.states):
        writer.writerow([f"{t:.6g}", *(f"{v:.6g}" for v in e), f"{np.rad2deg(s[0]):.6g}", f"{np.rad2deg(s[1]):.6g}"])
    write_text_atomic(out / f"{stem}.csv", buffer.getvalue())
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, name in enumerate(("X (PF+)", "Y (INV+)", "Z (ABD+)")):
        ax.plot(traj.time, euler_deg[:, i], label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("foot Euler angle [deg]")
    # wrapped: six muscle names do not fit on one line of a 6-inch figure
    ax.set_title(textwrap.fill(f"Activation of {', '.join(muscles)} (cf. thesis Fig 6.3)", 60), fontsize=10)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure_atomic(fig, out / f"{stem}.png", dpi=120)
    plt.close(fig)
    q_final = traj.states[-1, :2]
    inside = bool(np.all(q_final >= model.q_lower) and np.all(q_final <= model.q_upper))
    return {
        "muscles": list(muscles),
        "final_euler_deg": {"x": float(euler_deg[-1, 0]), "y": float(euler_deg[-1, 1]), "z": float(euler_deg[-1, 2])},
        "final_joint_deg": {"ankle": float(np.rad2deg(q_final[0])), "subtalar": float(np.rad2deg(q_final[1]))},
        "within_model_range": inside,
        "files": [str(out / f"{stem}.csv"), str(out / f"{stem}.png")],
    }


def register(group: click.Group) -> None:
    @group.group("model")
    def model_group():
        """The ankle-foot model."""

    @model_group.command("info")
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
    def info(side, knee_deg, model_file, as_json):
        """Bodies, joints with axes, ligaments and muscles, mesh statistics."""
        summary = model_summary(_model(side, knee_deg=knee_deg, model_file=model_file), model_file)
        if as_json:
            emit_json(summary)
            return
        click.echo(f"ankle-foot model ({side} foot), {summary['frame']}")
        click.echo(f"  knee flexion {summary['knee_deg']['value']:g} deg ({summary['knee_deg']['source']}); "
                   f"model file: {summary['model_file'] or 'none (the default data)'}")
        for name, joint in summary["joints"].items():
            click.echo(f"  joint {name:9s} axis {np.round(joint['axis'], 3)}  + = {joint['positive']}, range {joint['range_deg']} deg")
        click.echo(f"  foot mass {summary['bodies']['foot']['mass_kg']:.3f} kg; interaction point {np.round(summary['interaction_point_m'], 4)} m")
        click.echo(f"  {len(summary['ligaments'])} ligaments: {', '.join(summary['ligaments'])}")
        click.echo(f"  {len(summary['muscles'])} muscles: {', '.join(summary['muscles'])}")

    @group.command("lengths")
    @with_pose
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def lengths(ankle_deg, subtalar_deg, side, knee_deg, model_file, as_json):
        """Element lengths and moment arms (-dL/dtheta, m) at a pose."""
        model = _model(side, knee_deg=knee_deg, model_file=model_file)
        data = lengths_at(model, pose_from_degrees(model, ankle_deg, subtalar_deg))
        if as_json:
            emit_json(data)
            return
        for kind in ("ligaments", "muscles"):
            click.echo(f"{kind}:")
            for name, v in data[kind].items():
                click.echo(f"  {name:8s} L = {1000 * v['length_m']:7.2f} mm   r = ({1000 * v['moment_arm_m'][0]:6.2f}, {1000 * v['moment_arm_m'][1]:6.2f}) mm")

    @group.command("wrench")
    @with_pose
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def wrench(ankle_deg, subtalar_deg, side, knee_deg, model_file, as_json):
        """Minimal-norm interaction wrench holding a pose (relaxed muscles), tensions, reaction moments."""
        model = _model(side, knee_deg=knee_deg, model_file=model_file)
        data = wrench_at(model, pose_from_degrees(model, ankle_deg, subtalar_deg))
        if as_json:
            emit_json(data)
            return
        w = data["wrench"]
        click.echo(f"holding wrench at ({ankle_deg}, {subtalar_deg}) deg, {data['frame']}:")
        click.echo("  F = ({Fx:.3f}, {Fy:.3f}, {Fz:.3f}) N   M = ({Mx:.3f}, {My:.3f}, {Mz:.3f}) N m".format(**w))
        for name, t in data["ligament_tension_N"].items():
            click.echo(f"  {name:8s} {t:9.2f} N")

    @group.command("passive")
    @click.option("--direction", type=click.Choice(["flexion", "inversion"]), required=True)
    @click.option("--peak", "peak_moment", type=Number(1e-3, 200.0, "N m"), default=30.0, show_default=True, help="Peak ramp moment [N m].")
    @click.option("--rate", type=Number(1e-3, 100.0, "N m/s"), default=1.0, show_default=True, help="Ramp rate [N m/s].")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
    @click.option("--gravity/--no-gravity", default=False, show_default=True,
                  help="Include the foot's weight (off: the tissue's own moment-angle curve, as in Fig 6.1).")
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def passive(direction, peak_moment, rate, out, gravity, side, knee_deg, model_file, as_json):
        """Slow moment-ramp virtual experiment (thesis 6.1.1), integrated in time."""
        from biomech.simulate import passive_ramp

        check_output_dir(out)
        model = _model(side, gravity, knee_deg, model_file)
        with output_folder(out):
            summary = write_passive_outputs(model, passive_ramp(model, direction, peak_moment, rate), out)
        summary["knee_deg"] = float(model.param("knee_deg"))
        if as_json:
            emit_json(summary)
            return
        click.echo(f"passive {direction}: angle at moment (deg): {summary['angle_deg_at_moment']}")

    @group.command("simulate")
    @click.option("--activate", required=True, help="Comma-separated muscles (GAS = both heads) or a Table 6.1 case A-D.")
    @click.option("--duration", type=Number(1e-3, 60.0, "s"), default=1.0, show_default=True, help="Simulated time [s].")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True)
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def simulate(activate, duration, out, side, knee_deg, model_file, as_json):
        """Muscle-driven motion from full activation (thesis Table 6.1 cases)."""
        from biomech.simulate import ACTIVATION_CASES, simulate_activation

        token = activate.strip()
        muscles = ACTIVATION_CASES[token.upper()] if token.upper() in ACTIVATION_CASES else \
            tuple(m.strip().upper() for m in token.split(",") if m.strip())
        if not muscles:
            raise AnkleRehabError("--activate: no muscle given")
        check_output_dir(out)
        model = _model(side, knee_deg=knee_deg, model_file=model_file)
        known = ("GAS", *model.muscle_names)
        unknown = [m for m in muscles if m not in known]
        if unknown:
            raise AnkleRehabError(f"--activate = {activate!r}: unknown muscle {unknown[0]!r}; allowed "
                                  f"{', '.join(known)} or a Table 6.1 case {', '.join(ACTIVATION_CASES)}")
        with output_folder(out):
            traj = simulate_activation(model, muscles, duration)
            summary = write_simulation_outputs(model, traj, muscles, out)
        if as_json:
            emit_json(summary)
            return
        e = summary["final_euler_deg"]
        click.echo(f"final foot Euler angles: X {e['x']:.1f}, Y {e['y']:.1f}, Z {e['z']:.1f} deg")

    # poses (deg) of compare-osim: neutral, the single-joint range ends and combined poses
    compare_poses_deg = [(0, 0), (20, 0), (-20, 0), (45, 0), (-35, 0), (0, 20), (0, -20), (20, 15), (-20, -15),
                         (35, -25), (-30, 25), (10, -10)]

    @model_group.command("export")
    @click.option("--format", "fmt", type=click.Choice(["osim"]), required=True, help="Model file format.")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
                  help="The .osim file; the bone meshes are written beside it.")
    @click.option("--mesh-format", type=click.Choice(["stl", "obj"]), default="stl", show_default=True)
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def export(fmt, out, mesh_format, side, knee_deg, model_file, as_json):
        """Write the model as an OpenSim 4 model (needs the optional opensim package; docs/opensim.rst)."""
        from biomech.opensim_export import export_osim

        model = _model(side, knee_deg=knee_deg, model_file=model_file)
        info = export_osim(model, out, mesh_format)
        if as_json:
            emit_json(info)
            return
        click.echo(f"wrote {info['osim']} (OpenSim {info['opensim_version']}) and {len(info['meshes'])} meshes")

    @model_group.command("import")
    @click.argument("osim_file", type=click.Path(dir_okay=False, path_type=Path))
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
                  help="The model file (.yaml) to write; the bone meshes go in <stem>_meshes/ beside it.")
    @side_option
    @click.option("--knee", "knee_deg", type=float, default=None,
                  help="Knee flexion in degrees at which the femur (gastrocnemius) points are mapped (allowed "
                       "0..120; default data/model.yaml's, 90). The model file is fixed at that knee angle.")
    @click.option("--json", "as_json", is_flag=True)
    def import_cmd(osim_file, out, side, knee_deg, as_json):
        """Import a subject's OpenSim model (gait2392 or Rajagopal style, scaled) as a model file: its bone
        meshes, ankle and subtalar joints, ankle muscles; the ligaments placed by the package's landmark
        rules on its bones (needs the optional opensim package; docs/opensim.rst)."""
        from anklerehab.commands.model_options import check_knee
        from biomech.opensim_import import import_osim

        info = import_osim(osim_file, out, side, check_knee(knee_deg))
        if as_json:
            emit_json(info)
            return
        click.echo(f"wrote {info['model_file']} and {len(info['meshes'])} meshes ({info['source']})")
        click.echo(f"  {len(info['muscles'])} muscles: {', '.join(info['muscles'])}")
        if info["muscles_left_out"]:
            click.echo(f"  not in the subject model (left out): {', '.join(info['muscles_left_out'])}")
        click.echo(f"  {len(info['ligaments'])} ligaments placed by the landmark rules; knee {info['knee_deg']:g} deg")

    @model_group.command("compare-osim")
    @click.argument("osim_file", type=click.Path(exists=True, dir_okay=False, path_type=Path))
    @side_option
    @model_options
    @click.option("--json", "as_json", is_flag=True)
    def compare_osim_cmd(osim_file, side, knee_deg, model_file, as_json):
        """Agreement of an exported .osim with the model at 12 poses (lengths, moment arms, forces)."""
        from biomech.opensim_export import compare_osim

        model = _model(side, knee_deg=knee_deg, model_file=model_file)
        poses = [q for q in np.deg2rad(compare_poses_deg)
                 if np.all(q >= model.q_lower) and np.all(q <= model.q_upper)]
        result = compare_osim(model, osim_file, poses)
        if as_json:
            emit_json(result)
            return
        click.echo(f"{osim_file} vs the model at {result['poses']} poses: largest differences")
        labels = {"muscle_length_m": "muscle length [m]", "ligament_length_m": "ligament length [m]",
                  "moment_arm_m": "muscle moment arm [m]", "ligament_force_rel": "ligament force [relative]",
                  "Q_ligaments_gravity_rel": "generalised force, ligaments + gravity [relative]",
                  "Q_relaxed_rel": "generalised force, relaxed muscles too [relative; Millard curves]"}
        for key, label in labels.items():
            click.echo(f"  {label:60s} {result['max_difference'][key]:.3g}")
