"""A subject's anatomy and attachments, as a model file's ``subject`` section describes them.

``anklerehab model import SUBJECT.osim`` (biomech.opensim_import) writes a model file whose
``subject`` mapping replaces the default (myo-sim) anatomy and attachment data::

    subject:
      source: imported from SUBJECT.osim (sha256 ...)
      side: right
      knee_deg: 90          # the knee angle the femur points were mapped at (fixed for this subject)
      bones:                # each bone: its mesh (metres, bone frame; relative to the model file) and
        tibia: {mesh: subject_meshes/tibia.stl, T_G_bone: [[4x4]], source: ...}   # its pose in G at neutral
        ...                 # tibia, fibula, talus, foot, toes
      joints:
        ankle: {position_G_m: [x, y, z], axis_G: [x, y, z], source: ...}   # + = plantarflexion
        subtalar: {position_G_m: [...], axis_G: [...], source: ...}       # + = inversion
      foot_inertia: {mass_kg: ..., com_G_m: [...], inertia_com_G_kgm2: [[3x3]], source: ...}
      attachments: {schema: anklerehab.attachments, ...}   # geometry.attachments format, these bone frames

G is the package's frame (docs/design.md: origin at the ankle centre, x medial, y anterior, z
inferior). :func:`subject_anatomy` checks every field and returns (Anatomy, AttachmentSet).
"""
from __future__ import annotations

import warnings
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from anklecore.errors import DataFileError
from geometry import meshes as _meshes
from geometry.anatomy import BONE_BODY, BONE_NAMES, Anatomy, Bone, FootInertia, Joint, _ro
from geometry.attachments import parse_attachments

KEYS = ("source", "side", "knee_deg", "bones", "joints", "foot_inertia", "attachments")


def _array(where: str, raw, shape) -> np.ndarray:
    try:
        a = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)):
        raise DataFileError(f"{where} = {raw!r}: expected {'x'.join(map(str, shape))} finite numbers")
    return a


def _mapping(where: str, raw, keys) -> Mapping:
    if not isinstance(raw, Mapping):
        raise DataFileError(f"{where} = {raw!r}: expected a mapping with keys {', '.join(keys)}")
    missing = [k for k in keys if k not in raw]
    if missing:
        raise DataFileError(f"{where}: missing {', '.join(missing)} (keys: {', '.join(keys)})")
    return raw


def resolve_mesh_paths(subject, base_dir: Path) -> dict:
    """The subject mapping with its bones' mesh paths made absolute (relative to ``base_dir``)."""
    out = dict(subject)
    bones = subject.get("bones")
    if isinstance(bones, Mapping):
        out["bones"] = {name: ({**b, "mesh": str((base_dir / str(b["mesh"])).resolve())}
                               if isinstance(b, Mapping) and "mesh" in b else b) for name, b in bones.items()}
    return out


def subject_anatomy(subject, where: str = "model file subject") -> tuple[Anatomy, object]:
    """(Anatomy, AttachmentSet) of a subject mapping (mesh paths absolute or relative to the cwd)."""
    s = _mapping(where, subject, KEYS)
    unknown = sorted(set(s) - set(KEYS))
    if unknown:
        raise DataFileError(f"{where}: unknown keys {', '.join(unknown)}; allowed {', '.join(KEYS)}")
    side = s["side"]
    if side not in ("right", "left"):
        raise DataFileError(f"{where}.side = {side!r}: allowed 'right' or 'left'")
    knee = s["knee_deg"]
    if isinstance(knee, bool) or not isinstance(knee, (int, float)) or not 0 <= knee <= 120:
        raise DataFileError(f"{where}.knee_deg = {knee!r}: expected a number in [0, 120] deg")
    bones_raw = _mapping(f"{where}.bones", s["bones"], BONE_NAMES)
    bones, T = {}, {}
    for name in BONE_NAMES:
        w = f"{where}.bones.{name}"
        b = _mapping(w, bones_raw[name], ("mesh", "T_G_bone"))
        Tb = _array(f"{w}.T_G_bone", b["T_G_bone"], (4, 4))
        R = Tb[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or not np.allclose(Tb[3], [0, 0, 0, 1]):
            raise DataFileError(f"{w}.T_G_bone: not a rigid transform (rotation part not orthonormal)")
        with warnings.catch_warnings():  # open bone meshes are fine for display and snapping
            warnings.simplefilter("ignore", _meshes.NotWatertightWarning)
            mesh = _meshes.load_mesh(Path(str(b["mesh"])), units="m", bone=name)
        faces = np.asarray(mesh.faces, np.int64)
        bones[name] = Bone(name, BONE_BODY[name], _ro(mesh.vertices), _ro(faces), str(b.get("source", b["mesh"])))
        T[name] = _ro(Tb)
    joints = {}
    for name in ("ankle", "subtalar"):
        w = f"{where}.joints.{name}"
        j = _mapping(w, _mapping(f"{where}.joints", s["joints"], ("ankle", "subtalar"))[name],
                     ("position_G_m", "axis_G"))
        axis = _array(f"{w}.axis_G", j["axis_G"], (3,))
        if not abs(np.linalg.norm(axis) - 1.0) < 1e-6:
            raise DataFileError(f"{w}.axis_G = {j['axis_G']!r}: not a unit vector")
        joints[name] = Joint(name, _ro(_array(f"{w}.position_G_m", j["position_G_m"], (3,))), _ro(axis),
                             str(j.get("source", where)))
    fi = _mapping(f"{where}.foot_inertia", s["foot_inertia"], ("mass_kg", "com_G_m", "inertia_com_G_kgm2"))
    mass = float(_array(f"{where}.foot_inertia.mass_kg", fi["mass_kg"], ()))
    if not mass > 0:
        raise DataFileError(f"{where}.foot_inertia.mass_kg = {fi['mass_kg']!r}: must be positive")
    inertia = FootInertia(mass, _ro(_array(f"{where}.foot_inertia.com_G_m", fi["com_G_m"], (3,))),
                          _ro(_array(f"{where}.foot_inertia.inertia_com_G_kgm2", fi["inertia_com_G_kgm2"], (3, 3))),
                          str(fi.get("source", where)))
    anatomy = Anatomy(side, float(np.deg2rad(knee)), MappingProxyType(bones), MappingProxyType(T),
                      MappingProxyType(joints), inertia, MappingProxyType({}), str(s["source"]))
    attachments = parse_attachments(s["attachments"], f"{where}.attachments")
    if attachments.side != side:
        raise DataFileError(f"{where}.attachments.side = {attachments.side!r}: the subject is {side!r}")
    return anatomy, attachments
