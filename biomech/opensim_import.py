"""Import of a subject's lower-limb OpenSim model (``.osim``, gait2392 or Rajagopal style, scaled)
as a model file (YAML) with its bone meshes beside it.

``opensim`` runs in a child process (biomech/opensim_writer.py ``inspect``; it cannot share a process
with our casadi, see biomech.opensim_export). What is read, and how it maps to the model:

- bodies ``tibia_<s>``, ``talus_<s>``, ``calcn_<s>`` (required), ``toes_<s>`` (optional, welded to the
  foot at mtp = 0 as in the default anatomy) and the parent of the tibia (the femur, for the
  gastrocnemius origins). The import pose: every coordinate at its default value, ankle, subtalar
  and toes at 0, the knee at ``knee_deg`` of flexion (the knee coordinate ``knee_angle_<s>``; its
  flexion sign is found from the motion: flexion moves the ankle posteriorly in the femur frame);
  the femur points are mapped into the tibia frame there, with the model's own knee kinematics;
- G (docs/design.md) is fixed to the tibia body frame (x anterior, y superior, z to the right in
  OpenSim's convention): R_G_tibia = M^T of biomech.opensim_export (the inverse of the export's
  map), origin at the ankle joint centre;
- the ankle and subtalar joints: one revolute coordinate each (PinJoint or CustomJoint), the axis
  from the child body's rotation at +0.2 rad (checked: a pure rotation by that angle about an axis
  through the joint frame origin), signs as in the export: theta_a = -ankle_angle, theta_s =
  subtalar_angle. The subject's coordinate ranges are not taken: the model's ranges
  (data/model.yaml) stay;
- bone meshes: every ``Mesh`` attached to those bodies (or their offset frames), with its scale
  factors, files resolved relative to the model file's folder, its ``Geometry`` folder and the
  parent folder's ``Geometry``; ``.vtp`` (ASCII), ``.stl``, ``.obj``, ``.ply``. Bones by body and
  file name: on the tibia body a file with 'fib' in its name is the fibula, the others the tibia;
  on the calcaneus body a file with 'toe' or 'bofoot' in its name is the toes, the others the foot;
  everything on the toes body is the toes. Written beside the model file (``<stem>_meshes/``, STL);
- the foot's inertia: calcn + toes (parallel-axis theorem); the talus mass is not modelled (the
  model's talus is massless, thesis assumption) and is stated in the source;
- muscles of the model's names (aliases ``MUSCLE_ALIASES``, e.g. gait2392 ``soleus_r``, Rajagopal
  ``soleus_r``, ours ``SOL``): F_max, l_opt, l_ts, pennation at l_opt, v_max and the path points
  (fixed points; conditional points active at the import pose whose coordinate is neither ankle nor
  subtalar; moving points that do not move with the ankle or subtalar). Wrapping surfaces are not
  imported (the model's paths are straight segments): the source says so. Muscles of ours the
  subject lacks are left out (listed in the result);
- ligaments: placed by the package's own landmark rules (geometry.place_default_ligaments) on the
  subject's bones, with the default laws (data/attachments.yaml); rest lengths by the model's rule.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import trimesh
import yaml

from anklecore.errors import AnkleRehabError, DataFileError
from anklecore.io import atomic_write, check_output_file
from biomech.opensim_export import M_G_TO_OSIM, _run_writer

MUSCLE_ALIASES = {
    "GAS_MED": ("gas_med", "med_gas", "gasmed"), "GAS_LAT": ("gas_lat", "lat_gas", "gaslat"),
    "SOL": ("sol", "soleus"), "TIBPOST": ("tibpost", "tib_post"), "FLEXDIG": ("flexdig", "flex_dig", "fdl"),
    "TIBANT": ("tibant", "tib_ant"), "PERBREV": ("perbrev", "per_brev"), "PERLONG": ("perlong", "per_long"),
    "PERTERT": ("pertert", "per_tert"), "EXTDIG": ("extdig", "ext_dig", "edl"),
}
MESH_SEARCH = ("", "Geometry", "../Geometry")
SUFFIX = {"right": "r", "left": "l"}


def _bone_of_mesh(body_key: str, file: str) -> str:
    name = Path(file).name.lower()
    if body_key == "tibia":
        return "fibula" if "fib" in name else "tibia"
    if body_key == "calcn":
        return "toes" if ("toe" in name or "bofoot" in name) else "foot"
    return {"talus": "talus", "toes": "toes"}[body_key]


def resolve_mesh_file(osim_path: Path, file: str, body: str) -> Path:
    """A mesh file named in the model, as OpenSim looks for it (the model's folder, its Geometry
    folder, ../Geometry); DataFileError naming every place looked at."""
    looked = []
    if Path(file).is_absolute():
        looked.append(Path(file))
    looked += [(osim_path.parent / d / file).resolve() for d in MESH_SEARCH]
    for p in looked:
        if p.is_file():
            return p
    raise DataFileError(f"{osim_path}: mesh file {file!r} of body {body} not found (looked in: "
                        f"{', '.join(str(p) for p in looked)})")


def _rot_axis(R) -> tuple[np.ndarray, float]:
    """Unit axis and angle of a rotation matrix."""
    angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0)))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v / np.linalg.norm(v), angle


def _joint_axis(osim_path, j) -> tuple[np.ndarray, np.ndarray]:
    """(origin, unit axis) in the tibia frame of a joint's motion at +delta (see module docstring)."""
    T0, T1 = np.array(j["T0"]), np.array(j["T1"])
    R = T1[:3, :3] @ T0[:3, :3].T
    t = T1[:3, 3] - R @ T0[:3, 3]
    axis, angle = _rot_axis(R)
    origin = np.array(j["origin"])
    if abs(angle - j["delta"]) > 1e-6 or np.linalg.norm((np.eye(3) - R) @ origin - t) > 1e-9:
        raise DataFileError(f"{osim_path}: joint {j['joint']} ({j['class']}): coordinate {j['coordinate']} at "
                            f"{j['delta']} rad turns its child by {angle:.6g} rad and/or moves the joint centre; the "
                            "import takes a revolute joint whose coordinate is its rotation angle")
    return origin, axis


def _inertia_matrix(six) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = six
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], float)


def _muscle_alias(name: str, side: str) -> str | None:
    base = name.lower()
    suffix = "_" + SUFFIX[side]
    if base.endswith(suffix):
        base = base[: -len(suffix)]
    for ours, aliases in MUSCLE_ALIASES.items():
        if base in aliases:
            return ours
    return None


def check_osim_file(path: Path) -> None:
    """Refuse, before OpenSim is started, a file that is not an OpenSim model (XML with an
    <OpenSimDocument> root holding a <Model>)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError, UnicodeDecodeError) as exc:
        raise DataFileError(f"{path}: not an OpenSim model file (not readable XML: {exc})") from None
    if root.tag != "OpenSimDocument" or root.find("Model") is None:
        raise DataFileError(f"{path}: not an OpenSim model file (root <{root.tag}>, expected <OpenSimDocument> "
                            "with a <Model>)")


def inspect_osim(path, side: str, knee_deg: float) -> dict:
    """The opensim child's description of a subject model (biomech/opensim_writer.py inspect)."""
    request = {"path": str(path), "side_suffix": SUFFIX[side], "knee_rad": math.radians(knee_deg)}
    with tempfile.TemporaryDirectory() as tmp:
        req = Path(tmp) / "request.json"
        req.write_text(json.dumps(request), encoding="utf-8")
        try:
            return _run_writer("inspect", str(req))
        except AnkleRehabError as exc:  # the child's ValueError names what is missing
            msg = str(exc)
            if "ValueError: " not in msg:
                raise
            raise DataFileError(msg.split("ValueError: ", 1)[1]) from None


def subject_from_osim(path, side: str = "right", knee_deg: float | None = None) -> tuple[dict, dict, list[str]]:
    """(subject mapping without meshes written, {bone: trimesh in its bone frame}, muscles left out)."""
    from biomech.model import load_model_constants
    from geometry import place_default_ligaments as placer
    from geometry.anatomy import Anatomy, Bone, FootInertia, Joint, BONE_BODY, _ro
    from geometry.attachments import AttachmentSet, PathPoint, load_attachments, make_element, Param

    path = Path(path)
    if side not in SUFFIX:
        raise AnkleRehabError(f"side = {side!r}: allowed 'right' or 'left'")
    if not path.is_file():
        raise DataFileError(f"{path}: OpenSim model file not found")
    check_osim_file(path)
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    knee_given = knee_deg is not None
    if knee_deg is None:
        knee_deg = float(np.rad2deg(load_model_constants().knee_angle))
    info = inspect_osim(path, side, knee_deg)
    fixed = re.search(r"knee ([0-9.eE+-]+) deg fixed", info.get("credits") or "")
    if info["knee"] is None and fixed:  # our own export: no knee joint, its femur points mapped at that angle
        if knee_given and abs(float(fixed.group(1)) - knee_deg) > 1e-9:
            raise DataFileError(f"{path}: exported at knee {fixed.group(1)} deg (its credits), --knee = {knee_deg:g}")
        knee_deg = float(fixed.group(1))
    where = f"imported from {path.name} (sha256 {sha[:16]}, OpenSim {info['opensim_version']})"
    M = M_G_TO_OSIM[side]
    R_G_tib = M.T
    det = float(np.linalg.det(M))
    o_a, a_a = _joint_axis(path, info["joints"]["ankle"])
    o_s, a_s = _joint_axis(path, info["joints"]["subtalar"])
    c = o_a  # the ankle centre (tibia frame): G's origin
    T_G_tib = np.eye(4)
    T_G_tib[:3, :3], T_G_tib[:3, 3] = R_G_tib, -R_G_tib @ c

    def to_G(p_tib):
        return R_G_tib @ np.asarray(p_tib, float) + T_G_tib[:3, 3]

    body_key = {info["tibia"]: "tibia", info["talus"]: "talus", info["calcn"]: "calcn"}
    if info["toes"]:
        body_key[info["toes"]] = "toes"
    parts: dict[str, list] = {b: [] for b in ("tibia", "fibula", "talus", "foot", "toes")}
    T_G_bone, bone_source = {}, {}
    for body, key in body_key.items():
        b = info["bodies"][body]
        T_body = T_G_tib @ np.array(b["T_tibia_body"])
        for m in b["meshes"]:
            file = resolve_mesh_file(path, m["file"], body)
            from geometry.meshes import NotWatertightWarning, load_mesh

            with warnings.catch_warnings():  # open bone meshes are fine for display and snapping
                warnings.simplefilter("ignore", NotWatertightWarning)
                mesh = load_mesh(file, units="m")
            v = np.asarray(mesh.vertices) * np.asarray(m["scale"], float)
            Tm = np.array(m["T_body_mesh"])
            v = v @ Tm[:3, :3].T + Tm[:3, 3]
            bone = _bone_of_mesh(key, m["file"])
            # every bone of one body shares its frame; the toes bone on the calcaneus body too
            if bone in T_G_bone and not np.allclose(T_G_bone[bone], T_body):
                # toes meshes on two bodies (calcn and toes): express in the first one's frame
                v = (np.linalg.inv(T_G_bone[bone]) @ T_body @ np.c_[v, np.ones(len(v))].T).T[:, :3]
            else:
                T_G_bone.setdefault(bone, T_body)
            parts[bone].append(trimesh.Trimesh(v, np.asarray(mesh.faces), process=False))
            bone_source.setdefault(bone, []).append(f"{m['file']} on body {body} (scale {m['scale']})")
    missing = [b for b, p in parts.items() if not p]
    if missing:
        have = {body: [m["file"] for m in info["bodies"][body]["meshes"]] for body in body_key}
        raise DataFileError(f"{path}: no mesh for bone(s) {', '.join(missing)} (meshes found: {have}); the import "
                            "needs tibia and fibula meshes on the tibia body (the fibula's file name containing "
                            "'fib'), talus, foot (calcaneus) and toes meshes")
    meshes = {}
    for bone, ps in parts.items():
        mesh = ps[0] if len(ps) == 1 else trimesh.util.concatenate(ps)
        if det < 0:  # G is the mirror image of a left body frame: keep outward normals in G
            mesh = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)[:, ::-1], process=False)
        meshes[bone] = mesh

    # foot inertia: calcn + toes in G
    comps, notes = [], []
    for body, key in body_key.items():
        if key not in ("calcn", "toes"):
            continue
        b = info["bodies"][body]
        if b["mass"] <= 0:
            continue
        T_body = T_G_tib @ np.array(b["T_tibia_body"])
        R = T_body[:3, :3]
        comps.append((b["mass"], R @ np.array(b["com"]) + T_body[:3, 3], R @ _inertia_matrix(b["inertia"]) @ R.T))
        notes.append(f"{body} {b['mass']:.4g} kg")
    if not comps:
        raise DataFileError(f"{path}: bodies {info['calcn']}{' and ' + info['toes'] if info['toes'] else ''} have no mass")
    mass = sum(m for m, _, _ in comps)
    com = sum(m * p for m, p, _ in comps) / mass
    I = sum(Ic + m * ((p - com) @ (p - com) * np.eye(3) - np.outer(p - com, p - com)) for m, p, Ic in comps)
    talus_mass = info["bodies"][info["talus"]]["mass"]
    inertia_src = f"{where}: " + " + ".join(notes) + (f"; {info['talus']} mass {talus_mass:.4g} kg not modelled "
                                                       "(massless talus, thesis assumption)" if talus_mass > 0 else "")

    # joints in G (axial vectors turn with det under the mirror; signs as biomech.opensim_export)
    ja, js = info["joints"]["ankle"], info["joints"]["subtalar"]
    joints = {
        "ankle": {"position_G_m": to_G(o_a).tolist(), "axis_G": (-det * (R_G_tib @ a_a)).tolist(),
                  "source": f"{where}: joint {ja['joint']} coordinate {ja['coordinate']} (negated: + = plantarflexion)"},
        "subtalar": {"position_G_m": to_G(o_s).tolist(), "axis_G": (det * (R_G_tib @ a_s)).tolist(),
                     "source": f"{where}: joint {js['joint']} coordinate {js['coordinate']}"},
    }

    # an Anatomy to place the ligaments on
    bones = {n: Bone(n, BONE_BODY[n], _ro(m.vertices), _ro(np.asarray(m.faces, np.int64)), where)
             for n, m in meshes.items()}
    T_ro = {n: _ro(T) for n, T in T_G_bone.items()}
    j_objs = {k: Joint(k, _ro(v["position_G_m"]), _ro(v["axis_G"]), v["source"]) for k, v in joints.items()}
    from types import MappingProxyType

    anatomy = Anatomy(side, math.radians(knee_deg), MappingProxyType(bones), MappingProxyType(T_ro),
                      MappingProxyType(j_objs), FootInertia(mass, _ro(com), _ro(I), inertia_src),
                      MappingProxyType({}), where)

    defaults = load_attachments()
    ligs = []
    for pl in placer.place(anatomy):
        (b0, p0), (b1, p1) = placer.to_bone_points(anatomy, pl)
        d = defaults.element(pl.name)
        params = {k: v for k, v in d.params.items() if k != "rest_length_m"}
        ligs.append(make_element(pl.name, "ligament",
                                 [PathPoint(b0, p0, None, "origin"), PathPoint(b1, p1, None, "insertion")], params,
                                 f"placed by geometry/place_default_ligaments.py on the bones {where}: {pl.how}",
                                 pl.description))

    # muscles: points into bone frames (femur -> tibia frame at the import pose)
    femur = info["femur"]
    bone_of_body = {info["tibia"]: "tibia", info["talus"]: "talus", info["calcn"]: "foot"}
    if info["toes"]:
        bone_of_body[info["toes"]] = "toes"
    found, mus = {}, []
    for m in info["muscles"]:
        ours = _muscle_alias(m["name"], side)
        if ours is None:
            continue
        if ours in found:
            raise DataFileError(f"{path}: muscles {found[ours]} and {m['name']} both map to {ours}")
        found[ours] = m["name"]
        if m["problem"]:
            raise DataFileError(f"{path}: muscle {m['name']}: {m['problem']}; the model's paths have fixed points")
        pts = []
        for k, (body, loc) in enumerate(m["points"]):
            label = "origin" if k == 0 else ("insertion" if k == len(m["points"]) - 1 else f"via{k}")
            if body == femur and femur != info["tibia"]:
                T = np.array(info["bodies"][femur]["T_tibia_body"])
                bone, p = "tibia", T[:3, :3] @ np.array(loc) + T[:3, 3]
                note = f"on {femur}, mapped into the tibia frame at knee {knee_deg:g} deg"
            elif body in bone_of_body:
                bone, p, note = bone_of_body[body], np.array(loc), None
                if bone == "toes" and not np.allclose(T_G_bone["toes"], T_G_tib @ np.array(info["bodies"][body]["T_tibia_body"])):
                    T = np.linalg.inv(T_G_bone["toes"]) @ T_G_tib @ np.array(info["bodies"][body]["T_tibia_body"])
                    p = T[:3, :3] @ p + T[:3, 3]
            else:
                raise DataFileError(f"{path}: muscle {m['name']} point {k} is on body {body}; the import takes "
                                    f"points on {', '.join([femur] + list(bone_of_body))}")
            if bone == "foot" and not np.allclose(T_G_bone["foot"], T_G_tib @ np.array(info["bodies"][body]["T_tibia_body"])):
                T = np.linalg.inv(T_G_bone["foot"]) @ T_G_tib @ np.array(info["bodies"][body]["T_tibia_body"])
                p = T[:3, :3] @ p + T[:3, 3]
            pts.append(PathPoint(bone, p, None, label, note))
        src = f"{where}: muscle {m['name']} ({m['class']})"
        if m["wrapping"]:
            src += "; its wrapping surfaces are not imported (straight segments between the path points)"
        params = {"F_max_N": Param(m["F_max"], "N", src), "optimal_fiber_length_m": Param(m["l_opt"], "m", src),
                  "tendon_slack_length_m": Param(m["l_ts"], "m", src),
                  "pennation_rad": Param(m["pennation"], "rad", src),
                  "max_contraction_velocity": Param(m["v_max"], "l_opt/s", src)}
        mus.append((ours, make_element(ours, "muscle", pts, params, src, defaults.element(ours).description
                                       if ours in defaults.names else "")))
    order = [e.name for e in defaults.muscles]
    mus.sort(key=lambda t: order.index(t[0]))
    left_out = [n for n in order if n not in found]
    if not mus:
        raise DataFileError(f"{path}: none of the model's ankle muscles found (looked for "
                            f"{', '.join(a[-1] + '_' + SUFFIX[side] for a in MUSCLE_ALIASES.values())})")
    attachments = AttachmentSet(tuple(ligs), tuple(e for _, e in mus), side, MappingProxyType({}),
                                f"ligaments and muscles {where}")
    subject = {
        "source": f"{where}; anklerehab model import",
        "side": side,
        "knee_deg": float(knee_deg),
        "bones": {n: {"T_G_bone": np.asarray(T_G_bone[n]).tolist(), "source": "; ".join(bone_source[n])}
                  for n in meshes},
        "joints": joints,
        "foot_inertia": {"mass_kg": float(mass), "com_G_m": com.tolist(), "inertia_com_G_kgm2": I.tolist(),
                         "source": inertia_src},
        "attachments": attachments.to_dict(),
    }
    return subject, meshes, left_out


def import_osim(path, out, side: str = "right", knee_deg: float | None = None) -> dict:
    """Write the model file ``out`` (YAML, ``subject`` section, geometry.subject) and its meshes in
    ``<stem>_meshes/`` beside it. Returns what was written and the muscles left out."""
    out = Path(out)
    if out.suffix not in (".yaml", ".yml"):
        raise AnkleRehabError(f"--out = {str(out)!r}: the model file name must end in .yaml")
    check_output_file(out)
    subject, meshes, left_out = subject_from_osim(path, side, knee_deg)
    mesh_dir = out.parent / f"{out.stem}_meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    for bone, mesh in meshes.items():
        rel = f"{mesh_dir.name}/{bone}.stl"
        with atomic_write(out.parent / rel, "wb") as fh:
            fh.write(mesh.export(file_type="stl"))
        subject["bones"][bone]["mesh"] = rel
    doc = {"description": f"subject model imported from {Path(path).name} (anklerehab model import)",
           "knee_deg": subject["knee_deg"], "subject": subject}
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110, allow_unicode=True)
    # what is written must load: check it through the model file reader before replacing anything
    tmp = out.parent / f".{out.name}.{os.getpid()}.tmp.yaml"
    try:
        tmp.write_text(text, encoding="utf-8")
        from biomech.model import build_model_from_file

        model = build_model_from_file(tmp, side=side)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return {"model_file": str(out), "meshes": sorted(str(mesh_dir / f"{b}.stl") for b in meshes),
            "side": side, "knee_deg": subject["knee_deg"], "muscles": list(model.muscle_names),
            "muscles_left_out": left_out, "ligaments": list(model.ligament_names),
            "source": subject["source"]}


def cached_import(path, side: str = "right", knee_deg: float | None = None) -> Path:
    """``--model SUBJECT.osim``: the model file imported once per (file content, side, knee) into
    the cache folder (``ANKLEREHAB_CACHE`` or ~/.cache/anklerehab, ``imported/``)."""
    from anklecore.compiled import cache_directory

    path = Path(path)
    if not path.is_file():
        raise DataFileError(f"--model = {str(path)!r}: OpenSim model file not found")
    key = hashlib.sha256(path.read_bytes() + f"|{side}|{knee_deg}".encode()).hexdigest()[:20]
    out = cache_directory() / "imported" / key / f"{path.stem}.yaml"
    if not out.is_file():
        import_osim(path, out, side, knee_deg)
    return out
