"""The studio's state without the browser: the attachment set being edited, the model built from it,
the element curves over the range of motion, undo, and saving with provenance.

Numbers come from the model's casadi Functions: the panel at a pose from ``f_lengths``,
``f_moment_arms`` and ``f_static`` (what ``anklerehab lengths`` / ``wrench`` print); an element's
curves while its points move from ``biomech.model.element_function`` mapped over the range grid (the
same expressions, with the element's points as an input, so no rebuild per mouse move), its rest
length by the model's own rule (``biomech.model.rest_length_by_rule``), the passive moment-angle
curves from ``f_static_given_f_mus`` with the moved ligament end points in ``p``. After an edit is
committed the model is rebuilt from the edited attachment set (``biomech.model.model_with_attachments``:
the model that ``--attachments FILE`` gives every command).
"""
from __future__ import annotations

import datetime as _dt
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError

N_CURVE = 61  # poses per sweep of the range of motion (ankle at theta_s = 0, subtalar at theta_a = 0)
N_NATURAL_GRID = 81  # per joint, of the natural-range grid of the rest-length rule (as the model builds it)
STUDIO_NOTE = "edited in studio"


@dataclass
class Edit:
    """One committed point move (for undo and the saved provenance)."""

    element: str
    index: int
    bone: str
    previous_m: list[float]  # bone frame, the file's side
    new_m: list[float]
    date: str


@dataclass
class Curves:
    """One element's curves over the two sweeps (SI units, radians) and the passive moments."""

    ankle_rad: np.ndarray
    subtalar_rad: np.ndarray
    length_m: dict  # sweep -> (N,)
    moment_arm_m: dict  # sweep -> (N,) about that sweep's joint
    force_N: dict  # sweep -> (N,)
    passive_moment_Nm: dict | None  # sweep -> (N,) resistive moment about that joint (None: after rebuild)
    rest_length_m: float | None
    seconds: float = 0.0  # time to compute these


@dataclass
class StudioSession:
    side: str = "right"
    knee_deg: float | None = None
    model_file: str | None = None
    attachments_file: str | None = None
    model: object = field(init=False, repr=False)
    attachments: object = field(init=False, repr=False)
    anatomy: object = field(init=False, repr=False)

    def __post_init__(self):
        from anklerehab.commands.model_options import load_overrides, model_from_options
        from geometry.anatomy import load_default_anatomy
        from geometry.attachments import load_attachments

        self.overrides = load_overrides(self.model_file)
        self.attachments = load_attachments(self.attachments_file)
        self.saved_attachments = self.attachments
        self.model = model_from_options(self.side, self.knee_deg, self.model_file,
                                        attachments_file=self.attachments_file)
        self.knee_deg_used = float(self.model.param("knee_deg"))
        self.anatomy = load_default_anatomy(self.side, knee_angle=float(np.deg2rad(self.knee_deg_used)))
        self.undo_stack: list[tuple[object, Edit]] = []
        self.edits: list[Edit] = []
        self._functions = {}
        self._setup_grids()

    # ---- grids and functions -------------------------------------------------------------------
    def _setup_grids(self) -> None:
        m = self.model
        self.ankle_grid = np.linspace(m.q_lower[0], m.q_upper[0], N_CURVE)
        self.subtalar_grid = np.linspace(m.q_lower[1], m.q_upper[1], N_CURVE)
        self.sweeps = {"ankle": np.vstack([self.ankle_grid, np.zeros(N_CURVE)]),
                       "subtalar": np.vstack([np.zeros(N_CURVE), self.subtalar_grid])}
        from biomech.model import natural_range_poses

        self.natural_poses = natural_range_poses(m.constants.natural_range, N_NATURAL_GRID)
        self._functions.clear()
        self._static_map = m.f_static_given_f_mus.map("static_sweep", "serial", N_CURVE, [1], [])
        self._base_static = {k: [np.asarray(v) for v in m.f_static.map(N_CURVE)(q, m.p_nominal)]
                             for k, q in self.sweeps.items()}

    def element_functions(self, name: str):
        """(over a sweep, over the natural-range grid): ``element_function(model, name)`` mapped."""
        if name not in self._functions:
            from biomech.model import element_function

            from anklecore.compiled import compiled_function

            f = element_function(self.model, name)
            args = [ca.SX.sym(n, f.sparsity_in(i)) for i, n in enumerate(f.name_in())]
            f_length = ca.Function(f"{f.name()}_length", args, [f(*args)[0]], f.name_in(), ["L"])
            # compiled once (cached on disk): the natural-range grid has thousands of poses
            # over poses only: the points and p are the same at every pose (not repeated per pose)
            self._functions[name] = (compiled_function(f.map(f"{f.name()}_sweep", "serial", N_CURVE, [1, 2], [])),
                                     compiled_function(f_length.map(f"{f.name()}_grid", "serial",
                                                                    self.natural_poses.shape[1], [1, 2], [])), f)
        return self._functions[name]

    def path(self, name: str):
        for pth in self.model.paths:
            if pth.name == name:
                return pth
        raise AnkleRehabError(f"element = {name!r}: unknown; known {[p.name for p in self.model.paths]}")

    # ---- at a pose -----------------------------------------------------------------------------------
    def check_pose_deg(self, ankle_deg: float, subtalar_deg: float) -> np.ndarray:
        return self.model.check_pose(np.deg2rad([ankle_deg, subtalar_deg]), "studio pose")

    def at_pose(self, q) -> dict:
        """Every element's length, moment arms and static tension at pose q (the CLI's numbers)."""
        from anklerehab.commands.model import lengths_at

        data = lengths_at(self.model, q)
        static = self.model.static(q)
        for name, v in data["ligaments"].items():
            v["tension_N"] = static["ligament_tension_N"][name]
        for name, v in data["muscles"].items():
            v["tension_N"] = static["muscle_force_N"][name]
        return data

    # ---- points ----------------------------------------------------------------------------------------
    def points_G0(self, name: str) -> np.ndarray:
        """The element's points in G at neutral, from the attachment set being edited."""
        return np.asarray(self.attachments.points_G(name, self.anatomy), float)

    def snap(self, name: str, index: int, p_G0) -> dict:
        """Where point ``index`` of ``name`` lands when dragged to ``p_G0`` (G at neutral): the nearest
        surface point of its bone (geometry's trimesh query), its distance, and whether an edit there is
        allowed (``AttachmentSet.move_point`` with snap: at most SNAP_MAX_DISTANCE_M, plausible length)."""
        e = self.attachments.element(name)
        if not 0 <= index < len(e.points):
            raise AnkleRehabError(f"element {name}: point index = {index} outside [0, {len(e.points) - 1}]")
        bone = e.points[index].bone
        p_bone = self.anatomy.to_bone(bone, np.asarray(p_G0, float))
        cp, dist = self.anatomy.bones[bone].closest_point(p_bone)
        p_file = p_bone if self.anatomy.side == self.attachments.side else p_bone * np.array([1.0, 1.0, -1.0])
        try:
            edited = self.attachments.move_point(name, index, bone, p_file, anatomy=self.anatomy, snap=True)
            problem = None
        except AnkleRehabError as exc:
            edited, problem = None, str(exc)
        return {"bone": bone, "snapped_G0": self.anatomy.to_G(bone, cp), "distance_m": float(dist),
                "edited": edited, "problem": problem}

    # ---- curves ---------------------------------------------------------------------------------------
    def curves(self, name: str, points_G0=None) -> Curves:
        """The element's length, moment arm and force over both sweeps with its points at ``points_G0``
        (default: the set's), its rest length by the model's rule, and (ligaments) the passive
        moment-angle curves of the whole model with its end points moved."""
        from biomech.model import rest_length_by_rule

        t0 = time.perf_counter()
        m = self.model
        pth = self.path(name)
        pts = self.points_G0(name) if points_G0 is None else np.asarray(points_G0, float)
        f_sweep, f_grid, f_one = self.element_functions(name)
        p = np.array(m.p_nominal, dtype=float)
        rest = None
        if pth.kind == "ligament":
            key = f"ligaments.{name}.rest_length_m"
            spec = self.attachments.element(name)
            if self.overrides is not None and key in self.overrides:
                rest = float(self.overrides.get(key))
            else:
                L_grid = np.asarray(f_grid(self.natural_poses, pts.ravel(), p)).ravel()
                rest, _ = rest_length_by_rule(
                    m.constants, spec, float(L_grid.min()), float(L_grid.max()),
                    lambda q: float(f_one(q, pts.ravel(), p)[0]),
                    float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
            p[m.param_index(key)] = rest
            for j, fname in enumerate(("origin_x_m", "origin_y_m", "origin_z_m", "insertion_x_m", "insertion_y_m",
                                       "insertion_z_m")):
                p[m.param_index(f"ligaments.{name}.{fname}")] = pts[0 if j < 3 else -1, j % 3]
        out = {"L": {}, "R": {}, "F": {}}
        passive = {} if pth.kind == "ligament" else None
        for i, (sweep, q) in enumerate(self.sweeps.items()):
            L, R, F = (np.asarray(v) for v in f_sweep(q, pts.ravel(), p))
            out["L"][sweep], out["F"][sweep] = L.ravel(), F.ravel()
            out["R"][sweep] = R.reshape(2, -1)[i] if R.shape[0] == 2 else R.reshape(-1, 2)[:, i]
            if passive is not None:
                f_mus = self._base_static[sweep][1]
                Q_int = np.asarray(self._static_map(q, p, f_mus)[2])
                passive[sweep] = -Q_int[i]  # the moment that holds the pose (+ = resisting plantarflexion/inversion)
        return Curves(self.ankle_grid, self.subtalar_grid, out["L"], out["R"], out["F"], passive, rest,
                      time.perf_counter() - t0)

    def passive_curves(self) -> dict:
        """The model's resistive moment over both sweeps (N m), from f_static."""
        return {sweep: -self._base_static[sweep][2][i] for i, sweep in enumerate(self.sweeps)}

    # ---- edits ----------------------------------------------------------------------------------------
    def commit(self, name: str, index: int, p_G0) -> Edit:
        """Move the point (snapped) and rebuild the model; refused (AnkleRehabError) if too far off."""
        result = self.snap(name, index, p_G0)
        if result["problem"]:
            raise AnkleRehabError(result["problem"])
        old = self.attachments.element(name).points[index]
        new = result["edited"].element(name).points[index]
        edit = Edit(name, index, result["bone"], [float(x) for x in old.position_m],
                    [float(x) for x in new.position_m], _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
        self.undo_stack.append((self.attachments, edit))
        self._set_attachments(result["edited"])
        self.edits.append(edit)
        return edit

    def undo(self) -> Edit | None:
        if not self.undo_stack:
            return None
        previous, edit = self.undo_stack.pop()
        self._set_attachments(previous)
        self.edits.remove(edit)
        return edit

    def _set_attachments(self, attachments) -> None:
        from biomech.model import model_with_attachments

        knee = None if self.knee_deg is None else float(self.knee_deg)
        self.model = model_with_attachments(attachments, self.side, knee, overrides=self.overrides)
        self.attachments = attachments
        self._setup_grids()

    # ---- saving ---------------------------------------------------------------------------------------
    def with_provenance(self):
        """The edited set with each moved point's note saying so: 'edited in studio', the date, the
        previous value (bone frame, m); the element's source names the edit too."""
        from dataclasses import replace
        from types import MappingProxyType  # noqa: F401

        s = self.attachments
        for edit in self.edits:
            e = s.element(edit.element)
            pts = list(e.points)
            pt = pts[edit.index]
            note = (f"{STUDIO_NOTE} {edit.date}: moved (snapped to the {edit.bone} surface) from "
                    f"{[round(v, 6) for v in edit.previous_m]} m")
            pts[edit.index] = replace(pt, note=note)
            source = e.source if STUDIO_NOTE in e.source else f"{e.source}; points {STUDIO_NOTE} (see the points' notes)"
            s = s._replace_element(e.name, replace(e, points=tuple(pts), source=source))
        return s

    def save(self, path) -> Path:
        """Write the edited attachments to ``path`` atomically (never the package's data)."""
        from geometry.attachments import is_package_data

        if path is None:
            raise AnkleRehabError("studio save: no attachment file to write (start the studio with --attachments FILE "
                                  "or give a file to save to)")
        if is_package_data(path):
            raise AnkleRehabError(f"studio save: {str(path)!r} is the package's own data (read-only); "
                                  "save to a file of your own")
        target = self.with_provenance().save(path)
        self.saved_attachments = self.attachments
        return target

    @property
    def dirty(self) -> bool:
        return self.attachments is not self.saved_attachments
