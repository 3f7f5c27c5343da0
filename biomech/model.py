"""The ankle-foot model (thesis Ch 5): a fixed shank, a massless talus and a rigid foot joined by the

ankle (talocrural) and subtalar revolute joints, loaded by ligaments, muscle-tendon units, gravity
and an external wrench at the interaction point on the sole.

Every expression is written once here in CasADi and compiled into ``casadi.Function`` objects; the
optimiser and the sensitivity analysis call the same Functions symbolically. All quantities are in
the global anatomical frame G (origin at the ankle centre, x medial, y anterior, z inferior; see
docs/design.md), SI units, radians.

Parameter vector ``p``: the ``in_p`` entries of the model's :class:`biomech.parameters.ParameterTable`
(``AnkleModel.parameters``), names in ``AnkleModel.param_names``:
  per ligament   ``ligaments.NAME.rest_length_m``, ``ligaments.NAME.A_N``, ``ligaments.NAME.B``,
  per muscle     ``muscles.NAME.F_max_N``, ``.tendon_slack_length_m``, ``.optimal_fiber_length_m``, ``.pennation_rad``,
  per ligament   ``ligaments.NAME.origin_x_m`` ... ``.insertion_z_m``: the end points in G at neutral (m).
Entries are found by name (``model.param_index``, ``model.parameters.pick``), never by position.

A model file (biomech.parameters) overrides any value of the table by the same names:
``build_model_from_file(path)`` or ``build_default_model(overrides=load_model_file(path))``.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, fields, replace
from functools import lru_cache
from pathlib import Path
from typing import Mapping

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError, ModelRangeError
from anklecore.io import read_yaml
from anklecore.resources import data_dir
from biomech import kinematics, ligament, muscle
from biomech import parameters as params
from biomech.parameters import ModelOverrides, Parameter, ParameterTable

DATA_DIR = data_dir()
MODEL_DATA_FILE = DATA_DIR / "model.yaml"

BODY_OF_BONE = {"tibia": "shank", "fibula": "shank", "femur": "shank", "talus": "talus", "foot": "foot", "toes": "foot"}
WRENCH_LABELS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
LIGAMENT_P = tuple(f.name for f in params.LIGAMENT_FIELDS)  # rest_length_m, A_N, B
MUSCLE_P = tuple(f.name for f in params.MUSCLE_FIELDS)  # F_max_N, tendon_slack_length_m, optimal_fiber_length_m, pennation_rad
ENDPOINT_P = tuple(f.name for f in params.ENDPOINT_FIELDS)  # origin_x_m ... insertion_z_m


@dataclass(frozen=True)
class ModelConstants:
    """Model-wide constants read from data/model.yaml (each with its source there)."""

    force_cap_N: float
    steady_state: str  # "lambda1" or "full"
    ankle_range: tuple[float, float]  # rad
    subtalar_range: tuple[float, float]  # rad
    gravity_G: tuple[float, float, float]
    knee_angle: float  # rad
    relaxation_reference_strain: float
    rest_length_rule: str = "range_end"  # or "onset_pose", "neutral_prestrain"
    end_range_strain: float = 0.06
    natural_range: tuple[tuple[float, float], tuple[float, float]] = ((-0.5236, 0.6981), (-0.3491, 0.3491))
    # rule onset_pose: (ligament, pose (rad, rad), tenses towards (rad, rad), source) per published pose
    onset_poses: tuple[tuple[str, tuple[float, float], tuple[float, float], str], ...] = ()
    # (model-file key, source) of the values a model file can set (biomech.parameters.MODEL_FIELDS)
    sources: tuple[tuple[str, str], ...] = field(default=(), repr=False, compare=False)

    def source(self, key: str) -> str:
        return dict(self.sources).get(key, "data/model.yaml")


def load_model_constants(path: str | Path = MODEL_DATA_FILE) -> ModelConstants:
    path = Path(path)
    data = read_yaml(path, "model constants")
    if not isinstance(data, dict) or data.get("schema") != "anklerehab.model":
        raise DataFileError(f"{path}: not an anklerehab.model file (field 'schema')")
    if data.get("version") != 1:
        raise DataFileError(f"{path}: field 'version' = {data.get('version')!r}, supported: 1")
    try:
        ankle = [np.deg2rad(v) for v in data["range_deg"]["ankle"]["value"]]
        subtalar = [np.deg2rad(v) for v in data["range_deg"]["subtalar"]["value"]]
        sources = tuple((key, str(data[key]["source"])) for key in
                        ("knee_deg", "ligament_force_cap_N", "gravity_G_mps2", "ligament_relaxation_reference_strain"))
        sources += (("ligament_rest_length.end_range_strain", str(data["ligament_rest_length"]["source"])),)
        constants = ModelConstants(
            force_cap_N=float(data["ligament_force_cap_N"]["value"]),
            steady_state=str(data["steady_state_tension"]["value"]),
            ankle_range=(float(ankle[0]), float(ankle[1])),
            subtalar_range=(float(subtalar[0]), float(subtalar[1])),
            gravity_G=tuple(float(g) for g in data["gravity_G_mps2"]["value"]),
            knee_angle=float(np.deg2rad(data["knee_deg"]["value"])),
            relaxation_reference_strain=float(data["ligament_relaxation_reference_strain"]["value"]),
            rest_length_rule=str(data["ligament_rest_length"]["rule"]),
            end_range_strain=float(data["ligament_rest_length"]["end_range_strain"]),
            natural_range=tuple(tuple(float(np.deg2rad(v)) for v in data["ligament_rest_length"]["natural_range_deg"][j])
                                for j in ("ankle", "subtalar")),
            onset_poses=tuple(_onset_pose(name, entry) for name, entry in
                              (data["ligament_rest_length"].get("onset_poses") or {}).items()),
            sources=sources,
        )
    except (KeyError, TypeError, IndexError, ValueError) as exc:
        raise DataFileError(f"{path}: missing or malformed field ({exc!r})") from exc
    if constants.rest_length_rule not in ("onset_pose", "range_end", "neutral_prestrain"):
        raise DataFileError(f"{path}: ligament_rest_length.rule = {constants.rest_length_rule!r}, "
                            "allowed: onset_pose, range_end, neutral_prestrain")
    if not 0.0 <= constants.end_range_strain < 0.5:
        raise DataFileError(f"{path}: ligament_rest_length.end_range_strain = {constants.end_range_strain}, "
                            "allowed [0, 0.5)")
    if constants.steady_state not in ("lambda1", "full"):
        raise DataFileError(f"{path}: steady_state_tension = {constants.steady_state!r}, allowed: lambda1, full")
    if not constants.force_cap_N > 0:
        raise DataFileError(f"{path}: ligament_force_cap_N = {constants.force_cap_N}, must be > 0")
    return constants


def _onset_pose(name, entry) -> tuple:
    """One ``ligament_rest_length.onset_poses`` entry of data/model.yaml (poses in degrees there)."""
    pose, towards = ([float(np.deg2rad(v)) for v in entry[k]] for k in ("pose_deg", "tenses_towards_deg"))
    if len(pose) != 2 or len(towards) != 2 or pose == towards:
        raise ValueError(f"onset_poses.{name}: pose_deg and tenses_towards_deg must be two different (theta_a, theta_s)")
    return str(name), tuple(pose), tuple(towards), str(entry["source"])


# model-file key -> (ModelConstants field, conversion from the file's unit)
_CONSTANT_OF_KEY = {
    "ligament_force_cap_N": ("force_cap_N", float),
    "gravity_G_mps2": ("gravity_G", tuple),
    "knee_deg": ("knee_angle", lambda v: float(np.deg2rad(v))),
    "ligament_relaxation_reference_strain": ("relaxation_reference_strain", float),
    "ligament_rest_length.end_range_strain": ("end_range_strain", float),
}


def _with_overrides(constants: ModelConstants, overrides: ModelOverrides | None) -> ModelConstants:
    """``constants`` with the model-wide values of a model file (their sources too)."""
    if not overrides:
        return constants
    changes, sources = {}, dict(constants.sources)
    for key, (name, convert) in _CONSTANT_OF_KEY.items():
        if key in overrides:
            changes[name] = convert(overrides.get(key))
            sources[key] = overrides.source(key)
    return replace(constants, **changes, sources=tuple(sources.items())) if changes else constants


def _read_only(a) -> np.ndarray | None:
    if a is None:
        return None
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class ElementPath:
    """A force element's path: ordered points, each fixed to a body, given at neutral in G."""

    name: str
    kind: str  # "ligament" or "muscle"
    bodies: tuple[str, ...]  # per point: "shank", "talus" or "foot"
    points_G0: np.ndarray = field(repr=False)  # (n, 3) neutral positions in G (read-only)

    def __post_init__(self):
        object.__setattr__(self, "points_G0", _read_only(self.points_G0))


@dataclass(frozen=True)
class AnkleModel:
    """Immutable ankle-foot model: data plus the compiled casadi Functions (see module docstring).

    Every array is read-only; ``with_params`` gives a changed copy of ``p_nominal``. ``data_hash``
    (computed once) identifies the data the Functions were built from: caches key on it."""

    side: str
    ligament_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    param_names: tuple[str, ...]
    p_nominal: np.ndarray = field(repr=False)
    q_lower: np.ndarray = field(repr=False)
    q_upper: np.ndarray = field(repr=False)
    axes: kinematics.BiaxialAxes = field(repr=False)
    x_E0: np.ndarray = field(repr=False)  # interaction point in G at neutral
    foot_mass: float = 0.0
    foot_com_G0: np.ndarray = field(default=None, repr=False)
    foot_inertia_G0: np.ndarray = field(default=None, repr=False)
    gravity_G: np.ndarray = field(default=None, repr=False)
    constants: ModelConstants = field(default=None, repr=False)
    paths: tuple[ElementPath, ...] = field(default=(), repr=False)
    lambda1: np.ndarray = field(default=None, repr=False)
    relaxation_time: np.ndarray = field(default=None, repr=False)
    muscle_vmax: np.ndarray = field(default=None, repr=False)  # optimal lengths per second
    ligament_smoothing: float = 0.0  # strain width of the smooth slack/taut switch; 0: the exact law
    dissipative: bool = True
    f_lengths: ca.Function = field(default=None, repr=False)
    f_moment_arms: ca.Function = field(default=None, repr=False)
    f_static: ca.Function = field(default=None, repr=False)
    f_foot_rotation: ca.Function = field(default=None, repr=False)
    f_interaction_point: ca.Function = field(default=None, repr=False)
    f_rhs: ca.Function = field(default=None, repr=False)
    f_element_forces: ca.Function = field(default=None, repr=False)
    f_stiffness: ca.Function = field(default=None, repr=False)
    f_mass_matrix: ca.Function = field(default=None, repr=False)
    f_energy: ca.Function = field(default=None, repr=False)
    f_static_lce: ca.Function = field(default=None, repr=False)
    f_rhs_passive: ca.Function = field(default=None, repr=False)
    f_wrench_map: ca.Function = field(default=None, repr=False)  # q -> G (2x6): Q_ext = G w, w = [F; M at x_E]  # (x=[q, qd, delta2], w_ext, p) -> (x_dot, f_lig, f_mus)
    f_static_given_f_mus: ca.Function = field(default=None, repr=False)  # (q, p, f_mus) -> f_static's outputs
    f_ligament_laws: ca.Function = field(default=None, repr=False)  # (L, L_dot, delta2, p) -> (f_lig, delta2_dot)
    parameters: ParameterTable = field(default=None, repr=False)  # names, values, units, sources
    anatomy: object = field(default=None, repr=False, compare=False)  # the geometry.anatomy.Anatomy built from
    data_hash: str = field(default="", init=False, compare=False)
    # with_ligament_smoothing's variants of this model by width, built once (a memo, not model data)
    _smoothing_variants: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        for name in _ARRAY_FIELDS:
            object.__setattr__(self, name, _read_only(getattr(self, name)))
        object.__setattr__(self, "data_hash", _data_hash(self))

    # -- pickling (the on-disk model cache): each casadi Function is stored serialized and restored
    # on first access, so a command loading the model pays only for the Functions it uses
    def __reduce__(self):
        state = {}
        for f in fields(self):
            v = self.__dict__[f.name]
            state[f.name] = _Deferred(v.serialize()) if isinstance(v, ca.Function) else v
        state["_smoothing_variants"] = {}
        # the anatomy (meshes, read-only mapping proxies) is not stored: only models on the package's
        # default anatomy are disk-cached (a subject's are built), and its users fall back to
        # geometry.anatomy.load_default_anatomy when a model has none
        state["anatomy"] = None
        return (_restore_model, (state,))

    def __getattribute__(self, name):
        v = object.__getattribute__(self, name)
        if type(v) is _Deferred:
            v = ca.Function.deserialize(v.text)
            object.__setattr__(self, name, v)
        return v

    # -- sizes and indices -------------------------------------------------------------
    @property
    def n_lig(self) -> int:
        return len(self.ligament_names)

    @property
    def n_mus(self) -> int:
        return len(self.muscle_names)

    @property
    def n_states(self) -> int:
        return 4 + self.n_lig + self.n_mus

    def muscle_parameters(self, p):
        """(F_max, l_ts, l_opt, pennation) of each muscle: entries of the parameter vector p (any type)."""
        return [self.parameters.pick(p, "muscles", name, MUSCLE_P) for name in self.muscle_names]

    def param_index(self, name: str) -> int:
        """Position of the named entry (e.g. ``ligaments.CFL.rest_length_m``) in p."""
        return self.parameters.index(name)

    def param(self, name: str):
        """Nominal value of any named model value (float; a tuple for vector values such as gravity)."""
        if name in self.parameters and self.parameters[name].in_p:
            return float(self.p_nominal[self.param_index(name)])
        return self.parameters[name].value

    def with_params(self, changes: Mapping[str, float] | None = None, /, **kw: float) -> np.ndarray:
        """A new read-only parameter vector: ``p_nominal`` with named entries changed, e.g.
        ``model.with_params({"ligaments.CFL.A_N": 10.0})``."""
        p = np.array(self.p_nominal, dtype=float)
        for name, value in {**(changes or {}), **kw}.items():
            p[self.param_index(name)] = value
        p.flags.writeable = False
        return p

    def check_pose(self, q, what: str = "pose") -> np.ndarray:
        """Refuse poses outside the model's range with a message naming the angle and range."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ModelRangeError(f"{what}: expected two finite angles (theta_a, theta_s), got {q!r}")
        for i, label in enumerate(("ankle angle theta_a", "subtalar angle theta_s")):
            if not self.q_lower[i] - 1e-12 <= q[i] <= self.q_upper[i] + 1e-12:
                raise ModelRangeError(
                    f"{what}: {label} = {np.rad2deg(q[i]):.2f} deg is outside the model range "
                    f"[{np.rad2deg(self.q_lower[i]):.1f}, {np.rad2deg(self.q_upper[i]):.1f}] deg"
                )
        return q

    # -- numeric conveniences (all through the casadi Functions) ----------------------------
    def static(self, q, p=None) -> dict:
        """Static (relaxed, activation 0) quantities at pose q as plain numpy data."""
        q = self.check_pose(q)
        p = self.p_nominal if p is None else p
        t_lig, f_mus, Q_int, w, M_a, M_s = (np.asarray(v).reshape(-1) for v in self.f_static(q, p))
        return {
            "ligament_tension_N": dict(zip(self.ligament_names, t_lig.tolist())),
            "muscle_force_N": dict(zip(self.muscle_names, f_mus.tolist())),
            "generalised_force_Nm": Q_int.tolist(),
            "wrench": dict(zip(WRENCH_LABELS, w.tolist())),
            "reaction_moment_Nm": {"ankle": M_a.tolist(), "subtalar": M_s.tolist()},
        }

    def neutral_state(self, q=(0.0, 0.0), p=None) -> np.ndarray:
        """State with the force elements relaxed at pose q: delta2 = 0, l_ce at static equilibrium."""
        p = self.p_nominal if p is None else p
        l_ce = np.asarray(self.f_static_lce(q, p)).reshape(-1)
        return np.concatenate([np.asarray(q, float), [0.0, 0.0], np.zeros(self.n_lig), l_ce])

    def with_ligament_smoothing(self, width: float) -> "AnkleModel":
        """The same model (data, parameters, axes) with its Functions rebuilt by the one definition
        (_build_functions) with ``ligament.elastic_force``'s smooth slack/taut switch of strain width
        ``width`` (0: the exact law). For gradient-based optimal control. Built once per width (a
        rebuild takes ~0.2 s, and every optimisation problem asks for it)."""
        width = float(width)
        if width == self.ligament_smoothing:
            return self
        if width in self._smoothing_variants:
            return self._smoothing_variants[width]
        from types import SimpleNamespace  # noqa: PLC0415

        from anklecore.compiled import cached_object  # noqa: PLC0415

        def build():
            inertia = SimpleNamespace(mass_kg=self.foot_mass, com_G=self.foot_com_G0, inertia_com_G=self.foot_inertia_G0)
            lig = [pth for pth in self.paths if pth.kind == "ligament"]
            mus = [pth for pth in self.paths if pth.kind == "muscle"]
            functions = _build_functions(self.axes, lig, mus, self.parameters, self.lambda1, self.relaxation_time,
                                         self.muscle_vmax, self.x_E0, inertia, self.gravity_G, self.constants,
                                         self.dissipative, width)
            return replace(self, ligament_smoothing=width, **functions)

        # data_hash covers everything the Functions are built from; the code is hashed beside it
        key = hashlib.sha256(repr((self.data_hash, width, _code_hash(), ca.CasadiMeta.version())).encode()).hexdigest()
        variant = self._smoothing_variants[width] = cached_object("ankle_model_smoothed", key, build)
        return variant


class _Deferred:
    """A serialized casadi Function of an unpickled AnkleModel, deserialized on first access."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text


def _restore_model(state: dict) -> "AnkleModel":
    model = object.__new__(AnkleModel)
    for name, value in state.items():
        object.__setattr__(model, name, value)
    return model


_ARRAY_FIELDS = ("p_nominal", "q_lower", "q_upper", "x_E0", "foot_com_G0", "foot_inertia_G0", "gravity_G",
                 "lambda1", "relaxation_time", "muscle_vmax")


def _data_hash(model: AnkleModel) -> str:
    """SHA-256 of everything the model's Functions are built from: parameter names and values, the
    fixed element values, element paths, ranges, axes, side, interaction point, foot inertia, gravity,
    the constants, smoothing and the dissipative flag. Equal data, equal hash (sources do not count)."""
    h = hashlib.sha256()

    def put(*items):
        for item in items:
            if isinstance(item, np.ndarray) or (isinstance(item, (list, tuple)) and item and
                                                all(isinstance(v, (int, float)) for v in item)):
                h.update(np.ascontiguousarray(np.asarray(item, dtype=float)).tobytes())
            else:
                h.update(repr(item).encode())
            h.update(b"|")

    put(model.side, tuple(model.param_names), model.ligament_names, model.muscle_names)
    for name in _ARRAY_FIELDS:
        v = getattr(model, name)
        put(name, np.zeros(0) if v is None else v)
    if model.axes is not None:
        put(model.axes.axis_ankle_G, model.axes.point_ankle_G, model.axes.axis_subtalar_G, model.axes.point_subtalar_G)
    for pth in model.paths:
        put(pth.name, pth.kind, pth.bodies, pth.points_G0)
    c = model.constants  # the constants the Functions use (the others act through p, paths, gravity_G)
    put(float(model.foot_mass), float(model.ligament_smoothing), bool(model.dissipative))
    if c is not None:
        put(float(c.force_cap_N), c.steady_state, float(c.relaxation_reference_strain))
    return h.hexdigest()


def _body_point(axes: kinematics.BiaxialAxes, body: str, q, p_G0):
    """Current position in G of a point fixed to ``body`` whose neutral position is ``p_G0``."""
    if body == "shank":
        return p_G0
    if body == "talus":
        return axes.transform_point_talus(q, p_G0)
    if body == "foot":
        return axes.transform_point_foot(q, p_G0)
    raise DataFileError(f"unknown body {body!r}; allowed: shank, talus, foot")


def _path_length(segments) -> ca.SX:
    return sum(ca.norm_2(seg) for seg in segments)


def build_model(anatomy, attachments, constants: ModelConstants | None = None, *, side: str = "right",
                gravity_G=None, dissipative: bool = True, axes: kinematics.BiaxialAxes | None = None,
                ligament_smoothing: float = 0.0, overrides: ModelOverrides | None = None) -> AnkleModel:
    """Assemble the model from an anatomy (geometry.anatomy) and attachment data (geometry.attachments).

    ``axes`` replaces the anatomy's joint axes, e.g. ``BiaxialAxes.from_tilts(rho, x_A, x_S)`` (the Ch 4
    tilt-angle parameterisation) or axes identified from measurements (robot_interface.identification).

    ``dissipative=False`` gives a conservative variant for energy checks: ligaments purely elastic
    (F_lig, no viscoelastic state change) and no muscle forces; the state layout is unchanged.

    ``ligament_smoothing`` > 0 (a strain width, e.g. 1e-3) builds every ligament expression with the
    smooth slack/taut switch of ``ligament.elastic_force``: for gradient-based optimal control only;
    check its results with the exact model (0, the default).

    ``overrides`` (:func:`load_model_file`) replace values of the data; an explicit ``gravity_G``
    wins over the file's. A ligament whose rest length or end points the file sets must be taut
    somewhere in the natural range and slack somewhere (else ``DataFileError``). The file's
    ``knee_deg`` must be the anatomy's knee angle (``build_default_model`` builds the anatomy for it).
    """
    overrides = overrides or ModelOverrides()
    constants = _with_overrides(constants or load_model_constants(), overrides)
    if "knee_deg" in overrides and abs(float(np.deg2rad(overrides.get("knee_deg"))) - float(anatomy.knee_angle)) > 1e-9:
        raise overrides.error("knee_deg", overrides.get("knee_deg"),
                              f"the anatomy given is at {np.rad2deg(anatomy.knee_angle):g} deg; build the model "
                              "with build_default_model(overrides=...) or build_model_from_file")
    # The model's constants describe the model: its knee angle is the anatomy's.
    knee_source = constants.source("knee_deg")
    if abs(float(anatomy.knee_angle) - constants.knee_angle) > 1e-9:
        knee_source = "given by the caller (knee_angle_deg)"
    constants = replace(constants, knee_angle=float(anatomy.knee_angle))
    if axes is None:
        ankle = anatomy.joint("ankle")
        subtalar = anatomy.joint("subtalar")
        axes = kinematics.BiaxialAxes.from_axes(
            np.asarray(ankle.axis_G, float), np.asarray(ankle.position_G, float),
            np.asarray(subtalar.axis_G, float), np.asarray(subtalar.position_G, float),
            source="myo-sim joints ankle_angle_r (negated: + = plantarflexion) and subtalar_angle_r",
        )
    inertia = anatomy.foot_inertia
    gravity = np.asarray(constants.gravity_G if gravity_G is None else gravity_G, float)

    # Interaction point: sole plane (lowest foot point in G, z inferior) directly below the ankle centre.
    sole_z = max(
        float(np.max(np.asarray(anatomy.to_G(bone, anatomy.bones[bone].mesh.vertices))[:, 2]))
        for bone in ("foot", "toes")
    )
    x_E0 = np.array([axes.point_ankle_G[0], axes.point_ankle_G[1], sole_z])

    known = {"ligaments": tuple(e.name for e in attachments.ligaments),
             "muscles": tuple(e.name for e in attachments.muscles)}
    for name in overrides.names():
        group, _, rest = name.partition(".")
        if group in params.GROUPS and rest.split(".")[0] not in known[group]:
            raise overrides.error(name, overrides.get(name), f"no such {group[:-1]} in {attachments.path or 'the attachment data'}; "
                                  f"known: {', '.join(known[group])}")

    paths, moved = [], set()
    for element in tuple(attachments.ligaments) + tuple(attachments.muscles):
        kind = "ligament" if element in attachments.ligaments else "muscle"
        bodies = tuple(BODY_OF_BONE[pt.bone] for pt in element.points)
        points = np.array(attachments.points_G(element, anatomy), float)
        if kind == "ligament":  # end points set by a model file (in G at neutral)
            for j, fname in enumerate(ENDPOINT_P):
                key = params.element_key("ligaments", element.name, fname)
                if key in overrides and overrides.get(key) != points[0 if j < 3 else -1, j % 3]:
                    points[0 if j < 3 else -1, j % 3] = overrides.get(key)
                    moved.add(key)
        if len(set(bodies)) < 2:
            raise DataFileError(f"element {element.name}: all points on body {bodies[0]!r}; it spans no joint")
        paths.append(ElementPath(element.name, kind, bodies, points))
    lig_paths = [pth for pth in paths if pth.kind == "ligament"]
    mus_paths = [pth for pth in paths if pth.kind == "muscle"]

    table, changed = _parameter_table(axes, attachments, constants, lig_paths, knee_source, gravity,
                                      gravity_G is not None, overrides)
    _check_ligament_overrides(axes, lig_paths, table, constants.natural_range, overrides, changed | moved)
    functions = _build_functions(axes, lig_paths, mus_paths, table,
                                 table.values("ligaments", known["ligaments"], "lambda1"),
                                 table.values("ligaments", known["ligaments"], "relaxation_time_s"),
                                 table.values("muscles", known["muscles"], "max_contraction_velocity"),
                                 x_E0, inertia, gravity, constants, dissipative, float(ligament_smoothing))
    return AnkleModel(
        side=side,
        ligament_names=known["ligaments"],
        muscle_names=known["muscles"],
        param_names=table.p_names,
        p_nominal=table.vector(),
        q_lower=np.array([constants.ankle_range[0], constants.subtalar_range[0]]),
        q_upper=np.array([constants.ankle_range[1], constants.subtalar_range[1]]),
        axes=axes,
        x_E0=x_E0,
        foot_mass=float(inertia.mass_kg),
        foot_com_G0=np.asarray(inertia.com_G, float),
        foot_inertia_G0=np.asarray(inertia.inertia_com_G, float),
        gravity_G=gravity,
        constants=constants,
        paths=tuple(paths),
        lambda1=table.values("ligaments", known["ligaments"], "lambda1"),
        relaxation_time=table.values("ligaments", known["ligaments"], "relaxation_time_s"),
        muscle_vmax=table.values("muscles", known["muscles"], "max_contraction_velocity"),
        ligament_smoothing=float(ligament_smoothing),
        dissipative=bool(dissipative),
        parameters=table,
        anatomy=anatomy,
        **functions,
    )


def _parameter_table(axes, attachments, constants: ModelConstants, lig_paths, knee_source: str, gravity,
                     gravity_given: bool, overrides: ModelOverrides) -> tuple[ParameterTable, frozenset]:
    """The model's ParameterTable: p entries in the order ligament (rest length, A, B), muscle
    (F_max, l_ts, l_opt, pennation), ligament end points; then the fixed per-element and model-wide
    values. Each value from the data, a model file overriding it."""
    fields = params.FIELDS

    def entry(group, element, fname, value, source):
        spec = fields[group][fname]
        key = params.element_key(group, element, fname) if group != "model" else fname
        if key in overrides:
            if overrides.get(key) != value:
                changed.add(key)
            value, source = overrides.get(key), overrides.source(key)
        return Parameter(key, tuple(float(v) for v in value) if spec.size > 1 else float(value), spec.unit, source,
                         group, element, fname, spec.in_p)

    lig_p, mus_p, ends_p, fixed, changed = [], [], [], [], set()
    shortest, longest = _length_extremes(axes, lig_paths, constants.natural_range)
    for element, pth, L_min, L_max in zip(attachments.ligaments, lig_paths, shortest, longest):
        rest, rest_source = rest_length_by_rule(
            constants, element, L_min, L_max,
            lambda q, pth=pth: float(ca.evalf(_path_lengths(axes, [pth], ca.DM(q))[0])),
            float(sum(np.linalg.norm(np.diff(pth.points_G0, axis=0), axis=1))))
        lig_p.append(entry("ligaments", element.name, "rest_length_m", rest, rest_source))
        lig_p += [entry("ligaments", element.name, f, element.param(f).value, element.param(f).source)
                  for f in LIGAMENT_P[1:]]
        ends = list(pth.points_G0[0]) + list(pth.points_G0[-1])
        ends_p += [entry("ligaments", element.name, f, v, f"data/attachments.yaml points of {element.name}: {element.source}")
                   for f, v in zip(ENDPOINT_P, ends)]
        fixed += [entry("ligaments", element.name, f.name, element.param(f.name).value, element.param(f.name).source)
                  for f in params.LIGAMENT_FIXED_FIELDS]
    for element in attachments.muscles:
        mus_p += [entry("muscles", element.name, f, element.param(f).value, element.param(f).source) for f in MUSCLE_P]
        fixed += [entry("muscles", element.name, f.name, element.param(f.name).value, element.param(f.name).source)
                  for f in params.MUSCLE_FIXED_FIELDS]
    knee_deg = round(float(np.rad2deg(constants.knee_angle)), 9)
    model = [
        Parameter("knee_deg", knee_deg, "deg", knee_source, "model", "", "knee_deg"),
        Parameter("ligament_force_cap_N", constants.force_cap_N, "N", constants.source("ligament_force_cap_N"),
                  "model", "", "ligament_force_cap_N"),
        Parameter("gravity_G_mps2", tuple(float(g) for g in gravity), "m/s^2",
                  "given by the caller (gravity_G)" if gravity_given else constants.source("gravity_G_mps2"),
                  "model", "", "gravity_G_mps2"),
        Parameter("ligament_relaxation_reference_strain", constants.relaxation_reference_strain, "1",
                  constants.source("ligament_relaxation_reference_strain"), "model", "",
                  "ligament_relaxation_reference_strain"),
        Parameter("ligament_rest_length.end_range_strain", constants.end_range_strain, "1",
                  constants.source("ligament_rest_length.end_range_strain"), "model", "",
                  "ligament_rest_length.end_range_strain"),
    ]
    return ParameterTable(tuple(model + lig_p + mus_p + ends_p + fixed)), frozenset(changed)


def _check_ligament_overrides(axes, lig_paths, table: ParameterTable, natural_range, overrides: ModelOverrides,
                              changed: frozenset) -> None:
    """A ligament whose rest length or end points a model file changes must be slack somewhere in
    the natural range and taut somewhere (at its end at the latest): else it would hold the foot at
    every pose, or never act. (Values equal to the data's pass unchecked.)"""
    touched = [pth for pth in lig_paths if any(params.element_key("ligaments", pth.name, f) in changed
                                               for f in ("rest_length_m",) + ENDPOINT_P)]
    if not touched:
        return
    L_min, L_max = _length_extremes(axes, touched, natural_range)
    for pth, lo, hi in zip(touched, L_min, L_max):
        key = params.element_key("ligaments", pth.name, "rest_length_m")
        l0 = float(table[key].value)
        what = key if key in overrides else f"{key} (from the rule, with the file's end points of {pth.name})"
        allowed = (f"allowed ({lo:.6g}, {hi:.6g}) m, its shortest and longest length over the natural range "
                   "(data/model.yaml ligament_rest_length.natural_range_deg)")
        if l0 <= lo:
            raise overrides.error(what, l0, f"taut at every pose of the natural range (strain "
                                  f"{lo / l0 - 1:.3g} to {hi / l0 - 1:.3g}); {allowed}")
        if l0 >= hi:
            raise overrides.error(what, l0, f"slack at every pose of the natural range, its end included "
                                  f"(strain at most {hi / l0 - 1:.3g}); {allowed}")


def _path_lengths(axes, paths, q, endpoints=None):
    """Path lengths (5.18)-(5.19) of ``paths`` at q; ``endpoints[k]`` optionally replaces the first and
    last neutral point of path k (6-vector, for attachment sensitivities)."""
    lengths, all_points = [], []
    for k, pth in enumerate(paths):
        neutral = [ca.DM(pt) for pt in pth.points_G0]
        if endpoints is not None:
            neutral[0], neutral[-1] = endpoints[k][0:3], endpoints[k][3:6]
        pts = [_body_point(axes, body, q, pt) for body, pt in zip(pth.bodies, neutral)]
        all_points.append(pts)
        lengths.append(_path_length([pts[i + 1] - pts[i] for i in range(len(pts) - 1)]))
    return (ca.vertcat(*lengths) if lengths else ca.SX(0, 1)), all_points


def rest_length_by_rule(constants: ModelConstants, element, L_min: float, L_max: float, length_at,
                        neutral_length: float) -> tuple[float, str]:
    """(rest length l0 (m), its source) of a ligament by data/model.yaml's rule (ligament_rest_length):
    the element's own ``rest_length_m`` if it has one; else rule onset_pose (the length at the
    published onset pose, ``length_at(q)``, if the path lengthens from there in the direction the
    source gives), range_end ``max(L_max / (1 + end_range_strain), L_min)`` (``L_min``/``L_max``: the
    shortest/longest length over the natural range, :func:`natural_range_poses`) or neutral_prestrain
    (``neutral_length * (1 - prestrain)``)."""
    onset = {name: (pose, towards, src) for name, pose, towards, src in constants.onset_poses}
    range_end = max(L_max / (1.0 + constants.end_range_strain), L_min)
    range_end_source = (f"rule range_end (data/model.yaml ligament_rest_length): max(L_max / (1 + "
                        f"{constants.end_range_strain:g}), L_min), L_min / L_max = the shortest / longest "
                        "length over the natural range")
    if "rest_length_m" in element.params:
        rest, rest_source = element.param("rest_length_m").value, element.param("rest_length_m").source
    elif constants.rest_length_rule == "onset_pose" and element.name in onset:
        pose, towards, src = onset[element.name]
        L_pose, L_towards = length_at(pose), length_at(towards)
        pose_deg = ", ".join(f"{np.rad2deg(v):g}" for v in pose)
        if L_towards > L_pose:
            rest = L_pose
            rest_source = (f"rule onset_pose (data/model.yaml ligament_rest_length.onset_poses): the length at "
                           f"(theta_a, theta_s) = ({pose_deg}) deg; {src}")
        else:  # the model path shortens where the source says the ligament tenses: geometry disagrees
            rest = range_end
            rest_source = (f"{range_end_source}; the onset pose ({pose_deg}) deg of data/model.yaml is not used: "
                           "the model path shortens in the direction in which the source says the ligament "
                           f"tenses ({src})")
    elif constants.rest_length_rule in ("range_end", "onset_pose"):
        rest, rest_source = range_end, range_end_source
    else:
        rest = neutral_length * (1.0 - element.param("prestrain").value)
        rest_source = "rule neutral_prestrain (data/model.yaml): neutral length * (1 - prestrain)"
    return float(rest), rest_source


def natural_range_poses(natural_range, n_grid: int = 81) -> np.ndarray:
    """(2, n) poses of the natural range: the grid points inside the region bounded by the ellipse arcs
    through the four single-joint limits (combined extremes such as full plantarflexion with full
    eversion are not part of a natural range of motion)."""
    (a0, a1), (s0, s1) = natural_range
    A, S = np.meshgrid(np.linspace(a0, a1, n_grid), np.linspace(s0, s1, n_grid))
    scale_a = np.where(A >= 0, a1, -a0)
    scale_s = np.where(S >= 0, s1, -s0)
    inside = (A / scale_a) ** 2 + (S / scale_s) ** 2 <= 1.0 + 1e-12
    return np.vstack([A[inside], S[inside]])


def _length_extremes(axes, paths, natural_range, n_grid: int = 81) -> tuple[np.ndarray, np.ndarray]:
    """Each path's shortest and longest length over the natural range: the region bounded by the
    ellipse arcs through the four single-joint limits (combined extremes such as full plantarflexion
    with full eversion are not part of a natural range of motion)."""
    if not paths:
        return np.zeros(0), np.zeros(0)
    q = ca.SX.sym("q", 2)
    f = ca.Function("L", [q], [_path_lengths(axes, paths, q)[0]])
    poses = natural_range_poses(natural_range, n_grid)
    L = np.asarray(f.map(poses.shape[1])(poses))
    return L.min(axis=1), L.max(axis=1)


def _build_functions(axes, lig_paths, mus_paths, table: ParameterTable, lam1, tau, vmax, x_E0, inertia, gravity,
                     constants, dissipative=True, smoothing=0.0):
    n_lig, n_mus = len(lig_paths), len(mus_paths)
    SX = ca.SX
    q = SX.sym("q", 2)
    qd = SX.sym("qd", 2)
    p = SX.sym("p", len(table.p_names))
    # The entries of p by name: per ligament (l0, A, B), per muscle (F_max, l_ts, l_opt, pennation),
    # per ligament its end points (6-vector).
    lig_p = [table.pick(p, "ligaments", pth.name, LIGAMENT_P) for pth in lig_paths]
    mus_p = [table.pick(p, "muscles", pth.name, MUSCLE_P) for pth in mus_paths]
    ends_p = [ca.vertcat(*table.pick(p, "ligaments", pth.name, ENDPOINT_P)) for pth in lig_paths]
    F_cap = constants.force_cap_N

    # Current point positions of every element; ligament end points come from p (attachment sensitivity).
    L_lig, lig_points = _path_lengths(axes, lig_paths, q, ends_p)
    L_mus, mus_points = _path_lengths(axes, mus_paths, q)
    J_lig = ca.jacobian(L_lig, q)
    J_mus = ca.jacobian(L_mus, q)

    # Foot kinematics: rotation, angular-velocity Jacobian, COM and interaction point.
    R_G_foot = axes.R_G_foot(q)
    J_omega = axes.angular_velocity_jacobian(q)  # 3x2: omega = J_omega qd
    x_com = axes.transform_point_foot(q, ca.DM(np.asarray(inertia.com_G, float)))
    x_E = axes.transform_point_foot(q, ca.DM(x_E0))
    J_com = ca.jacobian(x_com, q)
    J_E = ca.jacobian(x_E, q)
    g = ca.DM(gravity)
    m_f = float(inertia.mass_kg)
    Q_gravity = ca.mtimes(J_com.T, m_f * g)
    # Wrench map: generalised force of a wrench [F; M about x_E] applied to the foot.
    G_w = ca.horzcat(J_E.T, J_omega.T)  # 2x6

    # ---- statics -------------------------------------------------------------------------
    t_lig_static = []
    for k in range(n_lig):
        l0, A, B = lig_p[k]
        eps = (L_lig[k] - l0) / l0
        t_lig_static.append(ligament.steady_state_tension(eps, A, B, float(lam1[k]), F_thres=F_cap, mode=constants.steady_state,
                                                     smoothing=smoothing))
    f_mus_passive, lce_static = [], []
    for m in range(n_mus):
        F_max, l_ts, l_opt, penn = mus_p[m]
        f_mus_passive.append(muscle.static_passive_force(L_mus[m], F_max, l_opt, l_ts, penn))
        lce_static.append(muscle.static_passive_fiber_length(L_mus[m], F_max, l_opt, l_ts, penn))
    t_lig_static = ca.vertcat(*t_lig_static) if n_lig else SX(0, 1)
    f_mus_passive = ca.vertcat(*f_mus_passive) if n_mus else SX(0, 1)
    lce_static = ca.vertcat(*lce_static) if n_mus else SX(0, 1)
    # The statics below are written for given muscle forces (f_static_given_f_mus); f_static is them
    # at the static passive forces. Callers can then differentiate through the muscle equilibrium by
    # the implicit function theorem instead of through the unrolled Newton solve (optimize/).
    f_mus_static = SX.sym("f_mus", n_mus)

    Q_elements_static = -(ca.mtimes(J_lig.T, t_lig_static) + ca.mtimes(J_mus.T, f_mus_static))
    Q_int = Q_elements_static + Q_gravity
    # Minimal-norm holding wrench (6.3): G w = -Q_int, w = G^T (G G^T)^-1 (-Q_int).
    w_star = ca.mtimes(G_w.T, ca.solve(ca.mtimes(G_w, G_w.T), -Q_int))

    # Reaction moments (5.32)/(5.33) at rest, from the element forces as point loads (5.22)-(5.24).
    x_A = ca.DM(axes.point_ankle_G)
    x_S = axes.transform_point_talus(q, ca.DM(axes.point_subtalar_G))
    moment_about_A = SX.zeros(3)  # of all element loads on talus + foot
    moment_about_S = SX.zeros(3)  # of all element loads on the foot
    for paths_group, pts_group, tensions in ((lig_paths, lig_points, t_lig_static), (mus_paths, mus_points, f_mus_static)):
        for k, (pth, pts) in enumerate(zip(paths_group, pts_group)):
            for i, (body, p_i) in enumerate(zip(pth.bodies, pts)):
                if body == "shank":
                    continue
                direction = SX.zeros(3)
                if i + 1 < len(pts):
                    seg = pts[i + 1] - p_i
                    direction += seg / ca.norm_2(seg)
                if i > 0:
                    seg = p_i - pts[i - 1]
                    direction -= seg / ca.norm_2(seg)
                force = tensions[k] * direction
                moment_about_A += ca.cross(p_i - x_A, force)
                if body == "foot":
                    moment_about_S += ca.cross(p_i - x_S, force)
    F_ext, M_ext = w_star[0:3], w_star[3:6]
    gravity_force = m_f * g
    M_r_ankle = -(moment_about_A + M_ext + ca.cross(x_E - x_A, F_ext) + ca.cross(x_com - x_A, gravity_force))
    M_r_subtalar = -(moment_about_S + M_ext + ca.cross(x_E - x_S, F_ext) + ca.cross(x_com - x_S, gravity_force))

    static_names = ["t_lig", "f_mus", "Q_int", "w_star", "M_r_ankle", "M_r_subtalar"]
    f_static_given_f_mus = ca.Function(
        "ankle_static_given_f_mus", [q, p, f_mus_static],
        [t_lig_static, f_mus_static, Q_int, w_star, M_r_ankle, M_r_subtalar], ["q", "p", "f_mus_in"], static_names)
    static_out = f_static_given_f_mus(q, p, f_mus_passive)  # SX call: inlined
    f_static = ca.Function("ankle_static", [q, p], static_out, ["q", "p"], static_names)
    # Stiffness (9.1): derivative of the resistive moment -Q_int (what holds the pose) w.r.t. q.
    K = ca.jacobian(-static_out[2], q)
    f_stiffness = ca.Function("ankle_stiffness", [q, p], [K], ["q", "p"], ["K"])
    f_lengths = ca.Function("element_lengths", [q, p], [L_lig, L_mus], ["q", "p"], ["L_lig", "L_mus"])
    f_moment_arms = ca.Function("moment_arms", [q, p], [-J_lig, -J_mus], ["q", "p"], ["R_lig", "R_mus"])
    f_foot_rotation = ca.Function("R_G_foot", [q], [R_G_foot], ["q"], ["R_G_foot"])
    f_interaction_point = ca.Function("x_E", [q], [x_E], ["q"], ["x_E"])
    f_wrench_map = ca.Function("wrench_map", [q], [G_w], ["q"], ["G"])
    f_static_lce = ca.Function("static_lce", [q, p], [lce_static], ["q", "p"], ["l_ce"])

    # ---- dynamics (5.45)-(5.47) ---------------------------------------------------------------
    delta2 = SX.sym("delta2", n_lig)
    l_ce = SX.sym("l_ce", n_mus)
    act = SX.sym("activation", n_mus)
    w_ext = SX.sym("w_ext", 6)
    x = ca.vertcat(q, qd, delta2, l_ce)
    Ldot_lig = ca.mtimes(J_lig, qd)
    Ldot_mus = ca.mtimes(J_mus, qd)
    # The ligaments' laws (5.4)-(5.6) as functions of their own path lengths and rates: one definition
    # for the foot's dynamics below and for a state integrated along a recorded motion (biomech.relaxation).
    L_s, Ldot_s = SX.sym("L_lig", n_lig), SX.sym("L_dot_lig", n_lig)
    f_lig_s, delta2_dot_s = [], []
    for k in range(n_lig):
        l0, A, B = lig_p[k]
        lam = float(lam1[k])
        c2 = ligament.c2_from_relaxation_time(float(tau[k]), l0, A, B, lam, constants.relaxation_reference_strain)
        delta1 = L_s[k] - l0
        if dissipative:
            f_lig_s.append(ligament.viscoelastic_force(delta1, delta2[k], l0, A, B, lam, F_thres=F_cap, smoothing=smoothing))
            delta2_dot_s.append(ligament.delta2_rate(Ldot_s[k], delta2[k], l0, A, B, lam, c2, F_thres=F_cap,
                                                     smoothing=smoothing))
        else:
            f_lig_s.append(ligament.elastic_force(delta1 / l0, A, B, F_thres=F_cap, smoothing=smoothing))
            delta2_dot_s.append(SX(0))
    f_ligament_laws = ca.Function(
        "ligament_laws", [L_s, Ldot_s, delta2, p],
        [ca.vertcat(*f_lig_s) if n_lig else SX(0, 1), ca.vertcat(*delta2_dot_s) if n_lig else SX(0, 1)],
        ["L", "L_dot", "delta2", "p"], ["f_lig", "delta2_dot"])
    f_lig, delta2_dot = f_ligament_laws(L_lig, Ldot_lig, delta2, p)   # SX call: inlined
    f_mus, lce_dot = [], []
    for m in range(n_mus):
        F_max, l_ts, l_opt, penn = mus_p[m]
        v_max = float(vmax[m]) * l_opt
        if dissipative:
            f_mus.append(muscle.tendon_force(L_mus[m], l_ce[m], F_max, l_ts, penn))
            lce_dot.append(muscle.fiber_velocity(L_mus[m], l_ce[m], act[m], F_max, l_opt, l_ts, penn, v_max))
        else:
            f_mus.append(SX(0))
            lce_dot.append(SX(0))
    f_mus = ca.vertcat(*f_mus) if n_mus else SX(0, 1)
    lce_dot = ca.vertcat(*lce_dot) if n_mus else SX(0, 1)

    # Lagrangian mass matrix and velocity terms of the foot (equal to the projected (5.32)/(5.33)).
    I_G = ca.mtimes([R_G_foot, ca.DM(np.asarray(inertia.inertia_com_G, float)), R_G_foot.T])
    M = m_f * ca.mtimes(J_com.T, J_com) + ca.mtimes([J_omega.T, I_G, J_omega])
    omega = ca.mtimes(J_omega, qd)
    v_com = ca.mtimes(J_com, qd)
    a_com_bias = ca.jtimes(v_com, q, qd)  # (dJ/dt) qd
    alpha_bias = ca.jtimes(omega, q, qd)
    bias = m_f * ca.mtimes(J_com.T, a_com_bias) + ca.mtimes(
        J_omega.T, ca.mtimes(I_G, alpha_bias) + ca.cross(omega, ca.mtimes(I_G, omega)))
    Q = -(ca.mtimes(J_lig.T, f_lig) + ca.mtimes(J_mus.T, f_mus)) + Q_gravity + ca.mtimes(G_w, w_ext)
    qdd = ca.solve(M, Q - bias)
    x_dot = ca.vertcat(qd, qdd, delta2_dot, lce_dot)
    f_rhs = ca.Function("ankle_rhs", [x, act, w_ext, p], [x_dot], ["x", "activation", "w_ext", "p"], ["x_dot"])
    f_element_forces = ca.Function("element_forces", [x, p], [f_lig, f_mus], ["x", "p"], ["f_lig", "f_mus"])
    f_mass_matrix = ca.Function("mass_matrix", [q], [M], ["q"], ["M"])
    kinetic = 0.5 * ca.mtimes([qd.T, M, qd])
    potential_gravity = -m_f * ca.dot(g, x_com)
    f_energy = ca.Function("foot_energy", [q, qd], [kinetic, potential_gravity], ["q", "qd"], ["kinetic", "potential_gravity"])

    # Relaxed-patient reduction for optimal control: the muscle fibre dynamics (time constants of a
    # few ms) are far faster than an exercise (s), so each passive MTU carries its static force; the
    # state is [q, qdot, delta2]. Same expressions as above, with f_mus = the static passive force.
    x_passive = ca.vertcat(q, qd, delta2)
    Q_passive = -(ca.mtimes(J_lig.T, f_lig) + ca.mtimes(J_mus.T, f_mus_passive)) + Q_gravity + ca.mtimes(G_w, w_ext)
    x_dot_passive = ca.vertcat(qd, ca.solve(M, Q_passive - bias), delta2_dot)
    f_rhs_passive = ca.Function("ankle_rhs_passive", [x_passive, w_ext, p], [x_dot_passive, f_lig, f_mus_passive],
                                ["x", "w_ext", "p"], ["x_dot", "f_lig", "f_mus"])

    return dict(
        f_rhs_passive=f_rhs_passive, f_wrench_map=f_wrench_map,
        f_lengths=f_lengths, f_moment_arms=f_moment_arms, f_static=f_static, f_foot_rotation=f_foot_rotation,
        f_interaction_point=f_interaction_point, f_rhs=f_rhs, f_element_forces=f_element_forces,
        f_stiffness=f_stiffness, f_mass_matrix=f_mass_matrix, f_energy=f_energy, f_static_lce=f_static_lce,
        f_static_given_f_mus=f_static_given_f_mus, f_ligament_laws=f_ligament_laws,
    )


def build_default_model(side: str = "right", knee_angle_deg: float | None = None,
                        gravity_G: tuple[float, float, float] | None = None,
                        ligament_smoothing: float = 0.0, overrides: ModelOverrides | None = None,
                        attachments_file: str | Path | None = None) -> AnkleModel:
    """The default model: myo-sim anatomy, data/attachments.yaml (or the user's ``attachments_file``),
    data/model.yaml, with the values of a model file (``overrides``, :func:`load_model_file`) on top.
    Explicit ``knee_angle_deg`` and ``gravity_G`` win over the file's. Built once per distinct argument
    set (the last few kept; an attachment file by its path and content)."""
    overrides = overrides or ModelOverrides()
    if knee_angle_deg is not None:
        overrides = overrides.without("knee_deg")
    gravity = None if gravity_G is None else tuple(float(g) for g in np.asarray(gravity_G, float).reshape(3))
    return _default_model(side, None if knee_angle_deg is None else float(knee_angle_deg), gravity,
                          float(ligament_smoothing), overrides, _attachments_key(attachments_file))


def _attachments_key(path) -> tuple[str, str] | None:
    """(path, SHA-256 of the content) of a user attachment file: the model cache's key, so that an
    edited file is read again. None: the package's data/attachments.yaml."""
    if path is None:
        return None
    try:
        content = Path(path).read_bytes()
    except OSError as exc:
        raise DataFileError(f"--attachments = {str(path)!r}: cannot read the attachment file: "
                            f"{exc.strerror or exc}") from None
    return str(path), hashlib.sha256(content).hexdigest()


@lru_cache(maxsize=1)
def _code_hash() -> str:
    """SHA-256 of the code of anklecore, geometry and biomech (what builds a model from its data)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    for pkg in ("anklecore", "geometry", "biomech"):
        for f in sorted((root / pkg).glob("*.py")):
            h.update(f"{pkg}/{f.name}".encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def _model_cache_key(*args) -> str:
    """What the default model follows from: the code and data of anklecore, geometry and biomech
    (content), the myo-sim model files (path, size, modification time), the library versions and
    the arguments. For the on-disk model cache (a new process loads the model instead of building it)."""
    from geometry.myosim import models_dir

    h = hashlib.sha256(_code_hash().encode())
    for f in sorted(DATA_DIR.rglob("*")):
        if f.is_file() and "__pycache__" not in f.parts:
            h.update(str(f.relative_to(DATA_DIR)).encode() + b"\0" + f.read_bytes())
    myo = models_dir()
    for f in sorted(myo.rglob("*")):
        st = f.stat()
        h.update(f"{f.relative_to(myo)}|{st.st_size}|{st.st_mtime_ns}".encode())
    h.update(repr((ca.CasadiMeta.version(), np.__version__, args)).encode())
    return h.hexdigest()


@lru_cache(maxsize=8)
def _default_model(side, knee_angle_deg, gravity_G, ligament_smoothing, overrides, attachments_key=None) -> AnkleModel:
    args = (side, knee_angle_deg, gravity_G, ligament_smoothing, overrides, attachments_key)
    if overrides is not None and overrides.subject:
        # a subject's meshes are files the cache key does not read: built, not loaded from disk
        return _build_default_model(*args)
    from anklecore.compiled import cached_object

    return cached_object("ankle_model", _model_cache_key(*args), lambda: _build_default_model(*args))


def _build_default_model(side, knee_angle_deg, gravity_G, ligament_smoothing, overrides,
                         attachments_key=None) -> AnkleModel:
    from geometry.attachments import load_attachments

    attachments = load_attachments(None if attachments_key is None else attachments_key[0])
    return model_with_attachments(attachments, side, knee_angle_deg, gravity_G, ligament_smoothing, overrides)


def model_with_attachments(attachments, side: str = "right", knee_angle_deg: float | None = None,
                           gravity_G=None, ligament_smoothing: float = 0.0,
                           overrides: ModelOverrides | None = None) -> AnkleModel:
    """The default model with the points of ``attachments`` (a geometry.attachments.AttachmentSet, e.g.
    one being edited in the studio): ``build_default_model`` builds its models here (not cached)."""
    from geometry.anatomy import load_default_anatomy

    overrides = overrides or ModelOverrides()
    if knee_angle_deg is not None:
        overrides = overrides.without("knee_deg")
    constants = _with_overrides(load_model_constants(), overrides)
    knee = constants.knee_angle if knee_angle_deg is None else float(np.deg2rad(knee_angle_deg))
    if overrides.subject:  # a subject's anatomy (anklerehab model import; geometry.subject)
        import json

        from geometry.subject import subject_anatomy

        anatomy, attachments = subject_anatomy(json.loads(overrides.subject), f"model file {overrides.path}: subject")
        if anatomy.side != side:
            raise DataFileError(f"model file {overrides.path}: the subject is a {anatomy.side} foot, the {side} "
                                "one was asked for (import the other side's model)")
        if abs(knee - anatomy.knee_angle) > 1e-9:
            raise DataFileError(f"model file {overrides.path}: the subject was imported at knee "
                                f"{np.rad2deg(anatomy.knee_angle):g} deg, {np.rad2deg(knee):g} deg was asked for "
                                "(its femur points are mapped at that knee angle: re-import with --knee)")
        constants = replace(constants, knee_angle=anatomy.knee_angle)
        return build_model(anatomy, attachments, constants, side=side, gravity_G=gravity_G,
                           ligament_smoothing=ligament_smoothing, overrides=overrides)
    anatomy = load_default_anatomy(side=side, knee_angle=knee)
    return build_model(anatomy, attachments, constants, side=side, gravity_G=gravity_G,
                       ligament_smoothing=ligament_smoothing, overrides=overrides)


def load_model_file(path: str | Path) -> ModelOverrides:
    """Read a model file (YAML; biomech.parameters): the values it sets, checked for names (against
    the default attachment data), types and ranges. ``DataFileError`` names the file, key, value and
    allowed range. What needs the geometry (a ligament taut or slack across the whole natural range)
    is checked when the model is built."""
    from geometry.attachments import load_attachments

    attachments = load_attachments()
    elements = {"ligaments": tuple(e.name for e in attachments.ligaments),
                "muscles": tuple(e.name for e in attachments.muscles)}
    return params.read_model_file(path, elements)


def build_model_from_file(path: str | Path, side: str = "right", **kwargs) -> AnkleModel:
    """``build_default_model(side, overrides=load_model_file(path), **kwargs)``."""
    return build_default_model(side, overrides=load_model_file(path), **kwargs)


def element_function(model: AnkleModel, name: str) -> ca.Function:
    """One element on its own, its points free: ``element_NAME(q, points_G0, p) -> (L, R, force)``, with
    ``points_G0`` the element's n points in G at neutral (3n, x y z per point, each on its body of
    ``model.paths``), L the path length (5.18)-(5.19) (m), R = -dL/dq (1x2, m) and force the static
    tension (N): a ligament's steady-state tension of the model's law, a muscle's static passive force,
    with the element's values from ``p`` (its ``rest_length_m`` for a ligament). The same expressions
    as the model's Functions (``_body_point``, ``_path_length``, ``ligament``, ``muscle``), for moving
    points without rebuilding the model (the studio); map it over poses with ``.map(n)``."""
    paths = {pth.name: pth for pth in model.paths}
    if name not in paths:
        raise AnkleRehabError(f"element = {name!r}: unknown; known {list(paths)}")
    pth = paths[name]
    q = ca.SX.sym("q", 2)
    points = ca.SX.sym("points_G0", 3 * len(pth.bodies))
    p = ca.SX.sym("p", len(model.param_names))
    current = [_body_point(model.axes, body, q, points[3 * i:3 * i + 3]) for i, body in enumerate(pth.bodies)]
    L = _path_length([current[i + 1] - current[i] for i in range(len(current) - 1)])
    R = -ca.jacobian(L, q)
    if pth.kind == "ligament":
        k = model.ligament_names.index(name)
        l0, A, B = model.parameters.pick(p, "ligaments", name, LIGAMENT_P)
        force = ligament.steady_state_tension((L - l0) / l0, A, B, float(model.lambda1[k]),
                                              F_thres=model.constants.force_cap_N, mode=model.constants.steady_state,
                                              smoothing=model.ligament_smoothing)
    else:
        F_max, l_ts, l_opt, penn = model.parameters.pick(p, "muscles", name, MUSCLE_P)
        force = muscle.static_passive_force(L, F_max, l_opt, l_ts, penn)
    return ca.Function(f"element_{name}", [q, points, p], [L, R, force], ["q", "points_G0", "p"], ["L", "R", "force"])
