"""Export of the ankle-foot model to an OpenSim 4.x model file (``.osim``) with its bone meshes.

``opensim`` is an optional dependency (``pip install opensim``). Its PyPI wheel bundles its own
CasADi build, which cannot share a process with ours, so every number is computed here from the
model (its casadi Functions and data) and the opensim API runs in a child process
(``biomech/opensim_writer.py``). See docs/opensim.rst.

What is exported, and how it maps to the model (docs/design.md frame G: x medial, y anterior,
z inferior; OpenSim ground: x anterior, y superior, z to the right):

- bodies ``tibia_<s>`` (the shank, welded to ground), ``talus_<s>`` (massless, as ours) and
  ``calcn_<s>`` (the foot: calcaneus and toes as one rigid body, our mass, centre of mass and
  inertia about it). Every body frame coincides with ground at the neutral pose, its origin at the
  ankle centre, so a neutral point p_G is at ``M p_G`` in its body (M maps G to OpenSim axes; for a
  left foot M is a reflection, and the meshes are mirrored with it);
- joints ``ankle_<s>`` (talus on the shank) and ``subtalar_<s>`` (foot on the talus): CustomJoints
  with one rotation about our axis line through our joint point. Coordinates as OpenSim's and
  myo-sim's: ``ankle_angle_<s> = -theta_a`` (dorsiflexion +), ``subtalar_angle_<s> = theta_s``
  (inversion +); ranges are ours;
- the knee is fixed at the model's knee angle: the gastrocnemius origin is already mapped into the
  shank frame (geometry.anatomy), so the shank carries that point;
- muscles as ``Millard2012EquilibriumMuscle`` with our path points, F_max, l_opt, l_ts, pennation and
  v_max. Differences from biomech.muscle (thesis Sec. 5.2.2 with OpenSim's gait2392 spline curves):
  Millard's curves are its own quintic Bezier curves, set as close as its parameters allow: the
  tendon and passive-fibre strains at one normalised force are those of our curves (computed here),
  the other shape parameters stay Millard's defaults, so the curves differ in their toe regions; the
  pennation varies at constant fibre height (ours is constant); fibre damping 0.1 as ours. The
  tendon is rigid and there is no activation dynamics (``ignore_tendon_compliance``,
  ``ignore_activation_dynamics``), so the muscles add no states: the model matches the
  relaxed-patient reduction the planner uses (optimize.collocation: each relaxed muscle carries its
  static passive force, no muscle state), and exported plans (optimize.export ``.sto``) load for
  it as they are. Minimum activation 0 (relaxed, as ours);
- ligaments as ``ExpressionBasedPointToPointForce`` holding our law exactly: the relaxed steady-state
  tension of biomech.ligament.steady_state_tension (the model's ``steady_state`` mode, e.g.
  lambda1 F_lig) of the exponential law (5.1)-(5.2) with its linear cap above the force cap. Not
  exported: the viscoelastic state delta2 of (5.4)-(5.6) (the expression has no state), so a fast
  stretch gives the relaxed, not the instantaneous, force in OpenSim.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError
from anklecore.io import atomic_write
from biomech import muscle

WRITER = Path(__file__).with_name("opensim_writer.py")
MESH_FORMATS = ("stl", "obj")
# G -> OpenSim axes: x_O = y_G (anterior), y_O = -z_G (superior), z_O = -x_G (lateral on the right,
# i.e. to the right) or +x_G on the left (medial on the left is to the right): a reflection there.
M_G_TO_OSIM = {"right": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]),
               "left": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])}
BONES_OF_BODY = {"shank": ("tibia", "fibula"), "talus": ("talus",), "foot": ("foot", "toes")}


class OpenSimUnavailable(AnkleRehabError):
    """The optional ``opensim`` package is not importable."""


def names(side: str) -> dict:
    """OpenSim body, joint and coordinate names of a side (myo-sim's and gait2392's)."""
    s = "r" if side == "right" else "l"
    return {"shank": f"tibia_{s}", "talus": f"talus_{s}", "foot": f"calcn_{s}",
            "ankle_joint": f"ankle_{s}", "subtalar_joint": f"subtalar_{s}",
            "ankle": f"ankle_angle_{s}", "subtalar": f"subtalar_angle_{s}"}


def coordinate_paths(side: str) -> dict:
    """Component paths of the two coordinates, as OpenSim names their state variables."""
    n = names(side)
    return {"ankle": f"/jointset/{n['ankle_joint']}/{n['ankle']}",
            "subtalar": f"/jointset/{n['subtalar_joint']}/{n['subtalar']}"}


def to_opensim_coordinates(q) -> np.ndarray:
    """(theta_a, theta_s) -> (ankle_angle, subtalar_angle) = (-theta_a, theta_s) (also for rates)."""
    return np.asarray(q, float) * np.array([-1.0, 1.0])


def _strain_at_one(curve, lo: float, hi: float) -> float:
    """Where a (monotone on [lo, hi]) normalised curve of biomech.muscle reaches 1, by bisection."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(curve(mid)) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def ligament_expression(l0: float, A: float, B: float, scale: float, F_cap: float) -> str:
    """Our tension-only law in OpenSim's expression language (Lepton), of the distance ``d``:
    scale * (A (exp(B min(max(eps, 0), eps_crit)) - 1) + B (F_cap + A) max(eps - eps_crit, 0)),
    eps = (d - l0) / l0, eps_crit = ln(F_cap / A + 1) / B ((5.1)-(5.3); at eps_crit the exponential is
    F_cap, so the two terms give ligament.elastic_force's exponential and its linear cap)."""
    eps_crit = float(np.log(F_cap / A + 1.0) / B)
    eps = f"((d-{l0!r})/{l0!r})"
    return (f"{scale!r}*({A!r}*(exp({B!r}*min(max({eps},0),{eps_crit!r}))-1)"
            f"+{B * (F_cap + A)!r}*max({eps}-{eps_crit!r},0))")


def _inertia6(I) -> list[float]:
    I = np.asarray(I, float)
    return [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]


def model_spec(model, mesh_files: dict | None = None) -> dict:
    """Everything the writer needs, as plain JSON data (numbers from the model; see the module
    docstring). ``mesh_files``: body -> mesh file names (relative to the .osim)."""
    if model.side not in M_G_TO_OSIM:
        raise AnkleRehabError(f"side = {model.side!r}: allowed 'right' or 'left'")
    M = M_G_TO_OSIM[model.side]
    det = float(np.linalg.det(M))  # -1 on the left: an axial vector (rotation axis) flips with the mirror
    n = names(model.side)
    mesh_files = mesh_files or {}
    body_name = {"shank": n["shank"], "talus": n["talus"], "foot": n["foot"]}

    def pt(p_G):
        return (M @ np.asarray(p_G, float)).tolist()

    bodies = [
        {"name": n["shank"], "mass": 0.0, "com": [0.0, 0.0, 0.0], "inertia": [0.0] * 6,
         "meshes": list(mesh_files.get("shank", ()))},
        {"name": n["talus"], "mass": 0.0, "com": [0.0, 0.0, 0.0], "inertia": [0.0] * 6,
         "meshes": list(mesh_files.get("talus", ()))},
        {"name": n["foot"], "mass": float(model.foot_mass), "com": pt(model.foot_com_G0),
         "inertia": _inertia6(M @ model.foot_inertia_G0 @ M.T), "meshes": list(mesh_files.get("foot", ()))},
    ]
    ax = model.axes
    joints = [
        {"type": "weld", "name": f"ground_{n['shank']}", "parent": "ground", "child": n["shank"]},
        # ankle_angle = -theta_a: the coordinate turns about minus our (plantarflexion-positive) axis
        {"type": "custom", "name": n["ankle_joint"], "parent": n["shank"], "child": n["talus"],
         "location": pt(ax.point_ankle_G), "axis": (-det * (M @ ax.axis_ankle_G)).tolist(),
         "coordinate": n["ankle"], "range": [-float(model.q_upper[0]), -float(model.q_lower[0])]},
        {"type": "custom", "name": n["subtalar_joint"], "parent": n["talus"], "child": n["foot"],
         "location": pt(ax.point_subtalar_G), "axis": (det * (M @ ax.axis_subtalar_G)).tolist(),
         "coordinate": n["subtalar"], "range": [float(model.q_lower[1]), float(model.q_upper[1])]},
    ]
    tendon_strain = _strain_at_one(muscle.tendon_force_strain, 0.0, 0.2)
    fiber_strain = _strain_at_one(muscle.passive_force_length, 1.0, 1.6) - 1.0
    paths = {pth.name: pth for pth in model.paths}
    muscles = []
    for name, vmax in zip(model.muscle_names, model.muscle_vmax):
        F_max, l_ts, l_opt, penn = (model.param(f"muscles.{name}.{f}") for f in
                                    ("F_max_N", "tendon_slack_length_m", "optimal_fiber_length_m", "pennation_rad"))
        pth = paths[name]
        muscles.append({"name": name, "F_max": F_max, "l_opt": l_opt, "l_ts": l_ts, "pennation": penn,
                        "v_max": float(vmax), "rigid_tendon": True, "minimum_activation": 0.0,
                        "fiber_damping": muscle.DAMPING_DEFAULT,
                        "tendon_strain_at_one_norm_force": tendon_strain,
                        "fiber_strain_at_one_norm_force": fiber_strain,
                        "points": [[body_name[b], pt(p)] for b, p in zip(pth.bodies, pth.points_G0)]})
    c = model.constants
    ligaments = []
    for k, name in enumerate(model.ligament_names):
        pth = paths[name]
        if len(pth.bodies) != 2:
            raise DataFileError(f"ligament {name}: {len(pth.bodies)} path points; the OpenSim export takes "
                                "straight ligaments (two points) only")
        l0, A, B = (model.param(f"ligaments.{name}.{f}") for f in ("rest_length_m", "A_N", "B"))
        # the end points are model parameters (attachment sensitivity): take them from p
        ends = [model.param(f"ligaments.{name}.{f}") for f in
                ("origin_x_m", "origin_y_m", "origin_z_m", "insertion_x_m", "insertion_y_m", "insertion_z_m")]
        scale = float(model.lambda1[k]) if c.steady_state == "lambda1" else 1.0
        ligaments.append({"name": name, "body1": body_name[pth.bodies[0]], "point1": pt(ends[:3]),
                          "body2": body_name[pth.bodies[1]], "point2": pt(ends[3:]),
                          "expression": ligament_expression(l0, A, B, scale, float(c.force_cap_N))})
    return {"name": f"anklerehab_ankle_foot_{model.side}",
            "credits": f"anklerehab model export (model data sha256 {model.data_hash[:16]}, knee "
                       f"{model.param('knee_deg'):g} deg fixed)",
            "gravity": pt(model.gravity_G), "bodies": bodies, "joints": joints, "muscles": muscles,
            "ligaments": ligaments}


def opensim_available() -> bool:
    """True if ``import opensim`` works (checked in a child process, see the module docstring)."""
    res = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True, text=True)
    return res.returncode == 0


def _run_writer(*args: str) -> dict:
    res = subprocess.run([sys.executable, str(WRITER), *args], capture_output=True, text=True)
    if res.returncode == 1:
        raise OpenSimUnavailable("the OpenSim export needs the optional 'opensim' package (pip install opensim "
                                 f"or pip install 'anklerehab[test]'): {res.stderr.strip().splitlines()[-1:]}")
    if res.returncode != 0:
        raise AnkleRehabError(f"OpenSim failed: {(res.stderr.strip().splitlines() or ['no message'])[-1]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def export_osim(model, out, mesh_format: str = "stl") -> dict:
    """Write ``out`` (.osim) and the bone meshes beside it (``<stem>_<bone>.<mesh_format>``, bone
    frame = body frame, metres). Returns the files written and OpenSim's version."""
    from geometry.anatomy import load_default_anatomy

    out = Path(out)
    if out.suffix != ".osim":
        raise AnkleRehabError(f"--out = {str(out)!r}: the file name must end in .osim")
    if mesh_format not in MESH_FORMATS:
        raise AnkleRehabError(f"mesh format = {mesh_format!r}, allowed: {', '.join(MESH_FORMATS)}")
    if not opensim_available():
        raise OpenSimUnavailable("the OpenSim export needs the optional 'opensim' package "
                                 "(pip install opensim, or pip install 'anklerehab[test]')")
    out.parent.mkdir(parents=True, exist_ok=True)
    anatomy = model.anatomy or load_default_anatomy(side=model.side, knee_angle=float(np.deg2rad(model.param("knee_deg"))))
    M = M_G_TO_OSIM[model.side]
    mesh_files, written = {}, []
    for body, bones in BONES_OF_BODY.items():
        for bone in bones:
            mesh = anatomy.mesh_G(bone)  # outward normals in G
            mesh.vertices = np.asarray(mesh.vertices) @ M.T
            if np.linalg.det(M) < 0:  # a reflection turns the faces inside out
                mesh.faces = np.asarray(mesh.faces)[:, ::-1]
            fname = f"{out.stem}_{bone}.{mesh_format}"
            data = mesh.export(file_type=mesh_format)
            with atomic_write(out.parent / fname, "wb" if isinstance(data, bytes) else "w") as handle:
                handle.write(data)
            mesh_files.setdefault(body, []).append(fname)
            written.append(str(out.parent / fname))
    spec = model_spec(model, mesh_files)
    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "spec.json"
        spec_path.write_text(json.dumps(spec), encoding="utf-8")
        tmp_out = out.parent / f".{out.name}.{os.getpid()}.tmp.osim"
        try:
            info = _run_writer("build", str(spec_path), str(tmp_out))
            os.replace(tmp_out, out)
        finally:
            tmp_out.unlink(missing_ok=True)
    return {"osim": str(out), "meshes": written, "opensim_version": info["opensim_version"]}


def evaluate_osim(path, side: str, poses_q, muscles, ligaments) -> list[dict]:
    """OpenSim's values at our poses (theta_a, theta_s) for the named elements: per pose
    ``muscle_length``, ``muscle_moment_arm`` (per OpenSim coordinate), ``ligament_length``,
    ``ligament_force``, ``Q_ligaments_gravity``, ``Q_relaxed`` (generalised forces on the OpenSim
    coordinates). Runs OpenSim in a child process."""
    n = names(side)
    request = {"path": str(path), "coordinates": [n["ankle"], n["subtalar"]],
               "poses": [to_opensim_coordinates(q).tolist() for q in poses_q],
               "muscles": list(muscles), "ligaments": list(ligaments)}
    with tempfile.TemporaryDirectory() as tmp:
        req = Path(tmp) / "request.json"
        req.write_text(json.dumps(request), encoding="utf-8")
        return _run_writer("evaluate", str(req))["poses"]


def compare_osim(model, path, poses_q) -> dict:
    """Agreement of an exported .osim with ``model`` at poses (theta_a, theta_s): the largest
    differences of muscle and ligament lengths (m), muscle moment arms (m, ours mapped to OpenSim's
    coordinate signs), ligament forces (N), and generalised forces (N m; ligaments and gravity, and
    with relaxed muscles), each with the per-pose rows."""
    poses_q = np.asarray(poses_q, float).reshape(-1, 2)
    osim_rows = evaluate_osim(path, model.side, poses_q, model.muscle_names, model.ligament_names)
    sign = np.array([-1.0, 1.0])
    p = model.p_nominal
    zero_mus = np.zeros(model.n_mus)
    worst = {k: 0.0 for k in ("muscle_length_m", "ligament_length_m", "moment_arm_m", "ligament_force_rel",
                              "Q_ligaments_gravity_rel", "Q_relaxed_rel")}
    rows = []
    for q, o in zip(poses_q, osim_rows):
        L_lig, L_mus = (np.asarray(v).ravel() for v in model.f_lengths(q, p))
        _, R_mus = (np.asarray(v) for v in model.f_moment_arms(q, p))
        t_lig, f_mus, Q_int = (np.asarray(v).ravel() for v in model.f_static(q, p)[:3])
        Q_lg = np.asarray(model.f_static_given_f_mus(q, p, zero_mus)[2]).ravel()
        ours = {"Q_ligaments_gravity": Q_lg * sign, "Q_relaxed": Q_int * sign}
        row = {"pose_deg": np.rad2deg(q).tolist(),
               "muscle_length_m": float(np.max(np.abs(np.asarray(o["muscle_length"]) - L_mus))),
               "ligament_length_m": float(np.max(np.abs(np.asarray(o["ligament_length"]) - L_lig))),
               # OpenSim's moment arm about ankle_angle = -theta_a is minus ours about theta_a
               "moment_arm_m": float(np.max(np.abs(np.asarray(o["muscle_moment_arm"]) - R_mus * sign))),
               "ligament_force_rel": float(np.max(np.abs(np.asarray(o["ligament_force"]) - t_lig)
                                                  / np.maximum(np.abs(t_lig), 1e-9))),
               "ligament_force_N": {"ours": t_lig.tolist(), "opensim": o["ligament_force"]}}
        for key, Q in ours.items():
            Q_o = np.asarray(o[key])
            row[key + "_Nm"] = {"ours": Q.tolist(), "opensim": Q_o.tolist()}
            row[key + "_rel"] = float(np.max(np.abs(Q_o - Q)) / max(float(np.max(np.abs(Q))), 1e-9))
        for k in worst:
            worst[k] = max(worst[k], row[k])
        rows.append(row)
    return {"osim": str(path), "poses": len(rows), "max_difference": worst, "rows": rows}
