"""Time-parameterised exercises by direct collocation (CasADi Opti + Ipopt).

Dynamics: the core model's relaxed-patient reduction ``f_rhs_passive`` (x = [q, q̇, δ2], each
passive muscle-tendon unit carrying its static force). Why not the full state [q, q̇, δ2, l_ce]
of ``f_rhs``: the muscle fibre states relax within milliseconds, so a collocation step of
0.02-0.1 s cannot follow them (the NLP is stiff and Ipopt stalls at its iteration limit); for a
passive patient they sit at their static lengths anyway, which is what the reduction uses. The
ligament states δ2 relax in ~1 s, as slowly as an exercise moves, so they are kept by default
(``CollocationSettings.ligament_states``); without them (δ2 = 0) every ligament carries its relaxed
force λ1 F(ε), right for slow exercises and a smaller NLP.

Controls: the four actuator forces F of the platform; the robot applies the moment m = J_ωᵀ(Θ) F
to the foot (a pure moment, w_ext = [0; m]; the platform rotates about the ankle centre, which
carries the net force), Θ the foot's XYZ Euler angles. So the platform's moment capacity is the
bound |F_i| ≤ F_max and its workspace the stroke limits on the actuator lengths l(Θ), both from
``robot_interface.platform`` (symbolic).

Transcriptions: trapezoidal and Hermite-Simpson (separated form, midpoint states and controls).

Cost: ∫ [f_lig; f_mus; μ]ᵀ W [f_lig; f_mus; μ] dt (the integrand of (6.20) with the model's
ligament forces along the motion, the static muscle forces and the reaction-moment magnitudes of
``f_static``), + w_jerk ∫ |q⃛|² dt + w_force ∫ |F|² dt (+ w_time T with a free final time); the
trapezoidal rule, or Simpson's rule through the midpoints for Hermite-Simpson.

Constraints: the anatomical range, |q̇| ≤ v_max, |q̈| ≤ a_max, |q⃛| ≤ j_max (q̈ from the dynamics,
q⃛ by differences), per-ligament force ≤ limit, stroke and force limits, at the nodes (and the
Hermite-Simpson midpoints); boundary conditions per exercise type (every exercise starts with
relaxed ligaments, δ2 = 0; point-to-point and waypoints rest to rest, cyclic periodic in q and q̇
(``cycle_from_rest``: a cycle as rest-to-rest waypoints), holds at end range at rest).

Numerics: the NLP uses the model with the smooth slack/taut switch of the ligament law
(``CollocationSettings.ligament_smoothing``, a strain width; biomech.ligament.elastic_force): the
exact law has a kink at zero strain (slope A·B taut, 0 slack) wherever a ligament or its serial
spring (δ2) passes zero, and Ipopt's full Newton steps then jump across it in a cycle (N = 100,
(0,0) -> (20,10) deg: Maximum_Iterations with μ at 1e-11). Every result carries the optimum
re-evaluated with the exact law (``stats["exact_law"]``: δ2 re-integrated along the planned motion,
tensions, tension cost, force change needed). Decision variables are scaled to O(1) (angles in
rad, forces in units of ``force_scale_N``, δ2 in mm) and the rate limits are imposed as |rate / limit| ≤ 1, so that Ipopt
sees well-conditioned rows; the initial guess is a minimum-jerk path between the waypoints with
the actuator forces that make the model follow it (quasi-static holding plus inertia, the
minimum-norm F of the platform map) and relaxed ligaments.

Targets, limits, weights and the model parameters are ``opti.parameter``s: the NLP is built once
and re-solved warm. ``sensitivity`` gives d q*(t)/d p for selected model parameters by the implicit
function theorem through the solver (casadi.jacobian of the solver's output).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError, ModelRangeError
from optimize.spline_problem import SUCCESS_STATUSES, cost_terms, element_names, smoothed_model, weight_vector

SCHEMES = ("trapezoidal", "hermite-simpson")
NO_LIMIT = 1e6  # stands for "unlimited" inside parameters (Ipopt needs finite constraint values)


# --- exercises -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Exercise:
    """An exercise's structure: waypoints (fraction of the duration in [0, 1], (θa, θs) rad), whether
    it is cyclic (periodic q, q̇) and whether it ends with a hold (the last ``hold_fraction`` of
    the duration at the last waypoint)."""

    kind: str
    waypoints: tuple[tuple[float, tuple[float, float]], ...]
    duration_s: float
    cyclic: bool = False
    hold_fraction: float = 0.0

    def __post_init__(self):
        if not self.duration_s > 0:
            raise AnkleRehabError(f"duration = {self.duration_s!r} s: must be positive")
        fr = [w[0] for w in self.waypoints]
        if len(fr) < 2 or fr[0] != 0.0 or fr[-1] != 1.0 or np.any(np.diff(fr) <= 0):
            raise AnkleRehabError(f"exercise waypoints: fractions must rise strictly from 0 to 1, got {fr}")
        if not 0 <= self.hold_fraction < 1:
            raise AnkleRehabError(f"hold_fraction = {self.hold_fraction}: allowed [0, 1)")

    @property
    def points(self) -> np.ndarray:
        return np.array([w[1] for w in self.waypoints], float)

    def with_points(self, points) -> "Exercise":
        pts = np.asarray(points, float).reshape(len(self.waypoints), 2)
        return Exercise(self.kind, tuple((f, tuple(p)) for (f, _), p in zip(self.waypoints, pts)),
                        self.duration_s, self.cyclic, self.hold_fraction)


def point_to_point(start, target, duration_s: float) -> Exercise:
    return Exercise("point_to_point", ((0.0, tuple(start)), (1.0, tuple(target))), duration_s)


def through_waypoints(points: Sequence, duration_s: float, fractions: Sequence[float] | None = None) -> Exercise:
    pts = np.asarray(points, float).reshape(-1, 2)
    fr = np.linspace(0, 1, len(pts)) if fractions is None else np.asarray(fractions, float)
    return Exercise("waypoints", tuple((float(f), tuple(p)) for f, p in zip(fr, pts)), duration_s)


# the cycle kinds, and the amplitude components (θa, θs) each one uses
CYCLE_KINDS = {"dorsi_plantar": (0,), "inversion_eversion": (1,), "circumduction": (0, 1)}


def cyclic(kind: str, amplitude_rad, duration_s: float, centre=(0.0, 0.0), n_points: int = 8) -> Exercise:
    """One cycle about ``centre``: 'dorsi_plantar' (θa ± A), 'inversion_eversion' (θs ± A) or
    'circumduction' (an ellipse with semi-axes (A_a, A_s))."""
    A = np.broadcast_to(np.asarray(amplitude_rad, float), (2,))
    c = np.asarray(centre, float)
    if kind == "dorsi_plantar":
        pts = [c, c + [A[0], 0], c, c - [A[0], 0], c]
        fr = [0, 0.25, 0.5, 0.75, 1]
    elif kind == "inversion_eversion":
        pts = [c, c + [0, A[1]], c, c - [0, A[1]], c]
        fr = [0, 0.25, 0.5, 0.75, 1]
    elif kind == "circumduction":
        ph = np.linspace(0, 2 * np.pi, n_points + 1)
        pts = [c + A * [np.cos(a), np.sin(a)] for a in ph]
        fr = ph / (2 * np.pi)
    else:
        raise AnkleRehabError(f"cyclic exercise kind = {kind!r}: allowed {', '.join(CYCLE_KINDS)}")
    return Exercise(f"cyclic_{kind}", tuple((float(f), tuple(p)) for f, p in zip(fr, pts)), duration_s, cyclic=True)


def cycle_from_rest(kind: str, amplitude_rad, duration_s: float, centre=(0.0, 0.0), n_points: int = 8) -> Exercise:
    """One cycle of ``cyclic``'s kinds that starts and ends at rest at ``centre`` (what a robot
    needs to begin from a still foot; repetitions pause there): the cycle's points as waypoints
    passed in motion, timed in proportion to the polygon's length; a circumduction goes out from
    the centre to its ellipse and back."""
    pts = cyclic(kind, amplitude_rad, duration_s, centre, n_points).points
    c = np.asarray(centre, float)
    if not np.allclose(pts[0], c):
        pts = np.vstack([c, pts, c])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    fr = np.r_[0.0, np.cumsum(seg)] / np.sum(seg)
    fr[-1] = 1.0
    return Exercise(kind, tuple((float(f), tuple(p)) for f, p in zip(fr, pts)), duration_s)


def hold_at_end_range(start, target, move_s: float, hold_s: float) -> Exercise:
    T = move_s + hold_s
    return Exercise("hold", ((0.0, tuple(start)), (1.0, tuple(target))), T, hold_fraction=hold_s / T)


# --- settings, limits, weights ---------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """Limits a plan is made under (SI, rad). Ligament limits by name (N); None: not limited."""

    velocity_max_rad_s: float = math.radians(60.0)
    acceleration_max_rad_s2: float = math.radians(600.0)
    jerk_max_rad_s3: float = 1e4
    actuator_force_max_N: float = 2000.0  # thesis Table 3.6
    actuator_speed_max_m_s: float | None = None  # None: the platform's actuator top speed
    ligament_force_max_N: Mapping[str, float] = field(default_factory=dict)
    q_lower_rad: tuple[float, float] | None = None  # None: the model's anatomical range
    q_upper_rad: tuple[float, float] | None = None

    def check(self, model) -> None:
        names = ("velocity_max_rad_s", "acceleration_max_rad_s2", "jerk_max_rad_s3", "actuator_force_max_N")
        for name in names + (("actuator_speed_max_m_s",) if self.actuator_speed_max_m_s is not None else ()):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise AnkleRehabError(f"limits: {name} = {v!r} is outside the allowed range (0, inf)")
        for k, v in self.ligament_force_max_N.items():
            if k not in model.ligament_names:
                raise AnkleRehabError(f"limits: unknown ligament {k!r}; allowed: {', '.join(model.ligament_names)}")
            if not (math.isfinite(v) and v > 0):
                raise AnkleRehabError(f"limits: ligament_force_max_N[{k!r}] = {v!r} is outside (0, inf)")
        lo, hi = self.range(model)
        if np.any(lo >= hi) or np.any(lo < model.q_lower - 1e-12) or np.any(hi > model.q_upper + 1e-12):
            raise AnkleRehabError(
                f"limits: range [{np.degrees(lo).round(2).tolist()}, {np.degrees(hi).round(2).tolist()}] deg is empty or "
                f"outside the model range [{np.degrees(model.q_lower).round(1).tolist()}, {np.degrees(model.q_upper).round(1).tolist()}] deg")

    def range(self, model):
        lo = np.asarray(model.q_lower if self.q_lower_rad is None else self.q_lower_rad, float)
        hi = np.asarray(model.q_upper if self.q_upper_rad is None else self.q_upper_rad, float)
        return lo, hi

    def as_dict(self) -> dict:
        """The limits as a plan records them (SI); the joint range only when it is not the model's."""
        out = {"velocity_max_rad_s": self.velocity_max_rad_s, "acceleration_max_rad_s2": self.acceleration_max_rad_s2,
               "jerk_max_rad_s3": self.jerk_max_rad_s3, "actuator_force_max_N": self.actuator_force_max_N,
               "ligament_force_max_N": dict(self.ligament_force_max_N)}
        if self.actuator_speed_max_m_s is not None:
            out["actuator_speed_max_m_s"] = self.actuator_speed_max_m_s
        if self.q_lower_rad is not None:
            out["q_lower_rad"] = list(self.q_lower_rad)
        if self.q_upper_rad is not None:
            out["q_upper_rad"] = list(self.q_upper_rad)
        return out


# the scalar keys of a limits file (degrees where people type angles): the Limits field each sets
# and its conversion to SI; besides them, ligament_force_max_N (name -> N) and range_deg
_SCALAR_LIMIT_KEYS = {"velocity_max_deg_s": ("velocity_max_rad_s", math.radians),
                      "acceleration_max_deg_s2": ("acceleration_max_rad_s2", math.radians),
                      "jerk_max_deg_s3": ("jerk_max_rad_s3", math.radians),
                      "actuator_force_max_N": ("actuator_force_max_N", float),
                      "actuator_speed_max_m_s": ("actuator_speed_max_m_s", float)}
_LIMIT_FILE_KEYS = (*_SCALAR_LIMIT_KEYS, "ligament_force_max_N", "range_deg")


def _finite_number(v) -> bool:
    """A finite int or float (not a bool; an int beyond the float range such as 10**400 is not)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= 1e308


def minimum_move_time(distance_rad: float, velocity_max: float, acceleration_max: float, from_rest: bool) -> float:
    """(s) the shortest time a joint can move ``distance_rad`` under |q̇| <= velocity_max; from rest to
    rest also under |q̈| <= acceleration_max (bang-bang, with a coast at the top speed when it is reached)."""
    d = abs(float(distance_rad))
    if not from_rest:
        return d / velocity_max
    if d <= velocity_max ** 2 / acceleration_max:
        return 2.0 * math.sqrt(d / acceleration_max)
    return d / velocity_max + velocity_max / acceleration_max


def check_reachable(exercise: "Exercise", limits: "Limits", free_time: bool = False,
                    duration_bounds_s: tuple[float, float] | None = None) -> None:
    """Refuse, before any solve, an exercise whose waypoints no motion within the velocity and
    acceleration limits can reach in their times: a necessary condition, per joint and segment (a rest
    to rest move, the first and last waypoint of a non-cyclic two-waypoint exercise, also under the
    acceleration limit). Without it Ipopt spends minutes proving infeasibility. ``free_time``: checked
    at the longest allowed duration."""
    T = float(duration_bounds_s[1]) if free_time and duration_bounds_s else float(exercise.duration_s)
    pts = exercise.points
    fr = [w[0] for w in exercise.waypoints]
    rest_to_rest = not exercise.cyclic and len(pts) == 2
    for k in range(len(pts) - 1):
        end = min(fr[k + 1], 1.0 - exercise.hold_fraction)
        dt = (end - fr[k]) * T
        for j, joint in enumerate(("theta_a", "theta_s")):
            need = minimum_move_time(pts[k + 1, j] - pts[k, j], limits.velocity_max_rad_s,
                                     limits.acceleration_max_rad_s2, rest_to_rest)
            if dt < need * (1.0 - 1e-6):
                raise AnkleRehabError(
                    f"exercise: {joint} from {math.degrees(pts[k, j]):.1f} to {math.degrees(pts[k + 1, j]):.1f} deg "
                    f"in {dt:.3g} s is unreachable: it needs at least {need:.3g} s at the velocity limit "
                    f"{math.degrees(limits.velocity_max_rad_s):.4g} deg/s"
                    + (f" and acceleration limit {math.degrees(limits.acceleration_max_rad_s2):.4g} deg/s^2"
                       if rest_to_rest else "") + "; give a longer duration or wider limits")


def limits_from_mapping(data, model, where: str = "limits") -> Limits:
    """Limits from a mapping as a limits file holds it (angles in degrees), e.g.
    ``{velocity_max_deg_s: 30, ligament_force_max_N: {ATaFL: 40}, range_deg: {ankle: [-20, 30]}}``;
    absent keys keep the defaults. Checked against ``model``: errors name the file and field."""
    if not isinstance(data, Mapping):
        raise AnkleRehabError(f"{where}: expected a mapping of limits, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - set(_LIMIT_FILE_KEYS))
    if unknown:
        raise AnkleRehabError(f"{where}: unknown field(s) {', '.join(unknown)}; allowed: {', '.join(_LIMIT_FILE_KEYS)}")
    kw = {}
    for key, (field_name, to_si) in _SCALAR_LIMIT_KEYS.items():
        if key not in data:
            continue
        v = data[key]
        if not (_finite_number(v) and v > 0):
            raise AnkleRehabError(f"{where}: {key} = {v!r}: allowed a number in (0, inf)")
        kw[field_name] = to_si(v)
    if "ligament_force_max_N" in data:
        lig = data["ligament_force_max_N"]
        if not isinstance(lig, Mapping) or not all(_finite_number(v) for v in lig.values()):
            raise AnkleRehabError(f"{where}: ligament_force_max_N must map ligament names to forces in N, got {lig!r}")
        kw["ligament_force_max_N"] = {str(k): float(v) for k, v in lig.items()}
    if "range_deg" in data:
        rng = data["range_deg"]
        if not isinstance(rng, Mapping) or set(map(str, rng)) - {"ankle", "subtalar"}:
            raise AnkleRehabError(f"{where}: range_deg must map ankle and/or subtalar to [lower, upper] deg, got {rng!r}")
        lo, hi = np.degrees(model.q_lower).tolist(), np.degrees(model.q_upper).tolist()
        for j, joint in enumerate(("ankle", "subtalar")):
            if joint in rng:
                pair = rng[joint]
                if not (isinstance(pair, Sequence) and len(pair) == 2
                        and all(_finite_number(v) for v in pair)):
                    raise AnkleRehabError(f"{where}: range_deg.{joint} = {pair!r}: expected [lower, upper] in degrees")
                m_lo, m_hi = lo[j], hi[j]
                lo[j], hi[j] = float(pair[0]), float(pair[1])
                if not m_lo - 1e-9 <= lo[j] < hi[j] <= m_hi + 1e-9:
                    raise AnkleRehabError(f"{where}: range_deg.{joint} = {list(pair)} deg: need lower < upper within the "
                                          f"model range [{m_lo:.1f}, {m_hi:.1f}] deg")
        kw["q_lower_rad"] = tuple(math.radians(v) for v in lo)
        kw["q_upper_rad"] = tuple(math.radians(v) for v in hi)
    limits = Limits(**kw)
    try:
        limits.check(model)
    except AnkleRehabError as exc:
        raise AnkleRehabError(f"{where}: {exc}") from None
    return limits


_POSITIVE = {"type": "number", "exclusiveMinimum": 0}
#: A limits file (YAML): the keys of limits_from_mapping, angles in degrees (jsonschema; anklecore.schema).
#: What needs the model (ligament names, the joint range inside the model's) is limits_from_mapping's.
LIMITS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "anklerehab limits file",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "velocity_max_deg_s": {**_POSITIVE, "unit": "deg/s"},
        "acceleration_max_deg_s2": {**_POSITIVE, "unit": "deg/s^2"},
        "jerk_max_deg_s3": {**_POSITIVE, "unit": "deg/s^3"},
        "actuator_force_max_N": {**_POSITIVE, "unit": "N"},
        "actuator_speed_max_m_s": {**_POSITIVE, "unit": "m/s"},
        "ligament_force_max_N": {"type": "object", "propertyNames": {"type": "string"},
                                 "additionalProperties": {**_POSITIVE, "unit": "N"}},
        "range_deg": {"type": "object", "additionalProperties": False,
                      "properties": {j: {"type": "array", "minItems": 2, "maxItems": 2,
                                         "items": {"type": "number", "minimum": -180, "maximum": 180, "unit": "deg"}}
                                     for j in ("ankle", "subtalar")}},
    },
}


def load_limits_file(path, model) -> Limits:
    """The limits of a limits file, checked against LIMITS_SCHEMA and then against ``model``
    (:func:`limits_from_mapping`). Errors name the file, field, value and allowed range."""
    from anklecore import schema
    from anklecore.io import read_yaml

    data = read_yaml(path, "limits file")
    if not isinstance(data, Mapping):
        raise DataFileError(f"{path}: expected a mapping of limits, got {type(data).__name__}")
    schema.check(data, LIMITS_SCHEMA, str(path))
    return limits_from_mapping(data, model, where=str(path))


@dataclass(frozen=True)
class CollocationSettings:
    n_intervals: int = 40
    scheme: str = "trapezoidal"
    ligament_states: bool = True  # δ2 as states (relaxation ~1 s); False: relaxed ligaments, δ2 = 0
    free_time: bool = False
    duration_bounds_s: tuple[float, float] = (0.5, 30.0)
    weight_time: float = 0.0
    weight_jerk: float = 1e-4  # smaller lets the trapezoidal optimum chatter at the node scale (Ipopt cycles)
    weight_force: float = 1e-6  # also fixes the actuator forces' null space (4 forces, 2 moments that move the foot)
    hessian: str = "exact"
    ipopt_tol: float = 1e-6
    max_iter: int = 300
    expand: bool = False  # measured on the default model: expand=True builds far longer than it saves
    force_scale_N: float = 100.0  # actuator forces are optimised in these units
    # strain width of the smooth slack/taut switch of the ligament law inside the NLP (biomech.ligament.
    # elastic_force): with the exact law (0) Ipopt cycles at the kink where a ligament or its serial
    # spring passes zero strain (N = 100, (0,0) -> (20,10) deg: Maximum_Iterations). Results carry the
    # exact-law re-evaluation in stats["exact_law"].
    ligament_smoothing: float = 3e-3

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise AnkleRehabError(f"scheme = {self.scheme!r}: allowed {', '.join(SCHEMES)}")
        if not isinstance(self.n_intervals, int) or self.n_intervals < 4:
            raise AnkleRehabError(f"n_intervals = {self.n_intervals!r}: need an integer >= 4")
        if not self.force_scale_N > 0:
            raise AnkleRehabError(f"force_scale_N = {self.force_scale_N!r}: must be positive")
        if not (isinstance(self.ligament_smoothing, (int, float)) and 0 <= self.ligament_smoothing <= 0.05):
            raise AnkleRehabError(f"ligament_smoothing = {self.ligament_smoothing!r}: allowed strain width [0, 0.05]")


@dataclass(frozen=True)
class CollocationResult:
    status: str
    success: bool
    t: np.ndarray
    x: np.ndarray  # (N+1) x n_x: [q, q̇, δ2 (with ligament states)]
    forces: np.ndarray  # (N+1) x n_act
    cost: float
    iterations: int
    solve_time_s: float
    duration_s: float
    stats: Mapping = field(default_factory=dict)
    forces_mid: np.ndarray | None = None  # Hermite-Simpson: forces at the interval midpoints
    cost_initial: float | None = None  # the cost of the minimum-jerk initial guess (same exercise)
    x_mid: np.ndarray | None = None  # Hermite-Simpson: states at the interval midpoints

    def force_at(self, t: float) -> np.ndarray:
        """The control as the scheme defines it: linear (trapezoidal) or quadratic through the
        midpoint (Hermite-Simpson) within each interval."""
        h = self.t[1] - self.t[0]
        k = int(min(max(np.floor(t / h), 0), len(self.t) - 2))
        s = (t - self.t[k]) / h
        a, b = self.forces[k], self.forces[k + 1]
        if self.forces_mid is None:
            return (1 - s) * a + s * b
        m = self.forces_mid[k]
        return 2 * (s - 0.5) * (s - 1) * a - 4 * s * (s - 1) * m + 2 * s * (s - 0.5) * b

    @property
    def q(self) -> np.ndarray:
        return self.x[:, 0:2]

    @property
    def qdot(self) -> np.ndarray:
        return self.x[:, 2:4]


def _platform_functions(platform):
    """Symbolic (Θ -> lengths, J_ω) of robot_interface.platform.Platform at its nominal centre."""
    th = ca.SX.sym("theta", 3)
    centre = ca.DM(platform.geometry.centre)
    out = platform.f_kinematics(th, centre)
    return ca.Function("platform_lJw", [th], [out[0], out[2]]), np.asarray(platform.geometry.length_min, float), \
        np.asarray(platform.geometry.length_max, float)


def _min_jerk(exercise, N: int, T: float):
    """q, q̇, q̈ at the N + 1 nodes: minimum-jerk pieces between the waypoints (rest at each),
    or one piece and a hold for hold exercises."""
    tau = np.linspace(0, 1, N + 1)
    fr = np.array([w[0] for w in exercise.waypoints])
    pts = exercise.points
    if exercise.hold_fraction > 0:
        fr, pts = np.array([0.0, 1 - exercise.hold_fraction, 1.0]), np.vstack([pts[0], pts[-1], pts[-1]])
    q, qd, qdd = np.zeros((N + 1, 2)), np.zeros((N + 1, 2)), np.zeros((N + 1, 2))
    for k in range(len(fr) - 1):
        sel = (tau >= fr[k]) & (tau <= fr[k + 1])
        d = (fr[k + 1] - fr[k]) * T
        s = (tau[sel] - fr[k]) / (fr[k + 1] - fr[k])
        dp = pts[k + 1] - pts[k]
        q[sel] = pts[k] + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, dp)
        qd[sel] = np.outer((30 * s**2 - 60 * s**3 + 30 * s**4) / d, dp)
        qdd[sel] = np.outer((60 * s - 180 * s**2 + 120 * s**3) / d**2, dp)
    return q, qd, qdd


def _node_functions(model, f_plat, nx: int, n_d: int, n_w: int, check_only: bool = False):
    """The per-node SX functions of one model: 'node' (x, F, p, w) -> (ẋ, cost integrand, f_lig,
    actuator lengths, actuator velocities), 'dyn' (x, F, p) -> ẋ, 'moment' (x, F) -> robot moment, 'forces_for'
    (x, q̈, p) -> the minimum-norm actuator forces that give q̈ (ẋ is affine in F). ``check_only``:
    one function (x, F, q̈_des, p, w) -> (ẋ, integrand, f_lig, minimum-norm force change to q̈_des)."""
    from biomech.kinematics import euler_xyz_from_R  # noqa: PLC0415  (one definition)

    n_lig = len(model.ligament_names)
    xs = ca.SX.sym("x", nx)
    F = ca.SX.sym("F", int(f_plat.size1_out(0)))
    w = ca.SX.sym("w", n_w)
    p = ca.SX.sym("p", len(model.p_nominal))
    qs = xs[0:2]
    L, Jw = f_plat(euler_xyz_from_R(model.f_foot_rotation(qs)))
    L_dot = ca.jtimes(L, qs, xs[2:4])  # actuator velocities, for the actuators' top speed
    moment = ca.mtimes(ca.transpose(Jw), F)
    x_model = xs if n_d else ca.vertcat(xs, ca.DM.zeros(n_lig))  # δ2 = 0: relaxed ligaments
    xdot_m, f_lig, f_mus = model.f_rhs_passive(x_model, ca.vertcat(ca.DM.zeros(3), moment), p)
    xdot = xdot_m[0:nx]
    _, _, _, _, M_a, M_s = model.f_static(qs, p)
    integrand = ca.dot(w, cost_terms(f_lig, f_mus, M_a, M_s))     # (6.20) with the dynamic tensions
    opts = {"cse": True}  # the dynamics and the statics share the element geometry
    qdd_des = ca.SX.sym("qdd", 2)
    B = ca.jacobian(xdot[2:4], F)
    r = qdd_des - ca.substitute(xdot[2:4], F, ca.DM.zeros(F.numel()))
    if check_only:  # what the exact-law check needs, in one function: + the force change giving q̈_des
        return ca.Function("check", [xs, F, qdd_des, p, w],
                           [xdot, integrand, f_lig, ca.mtimes(B.T, ca.solve(ca.mtimes(B, B.T), qdd_des - xdot[2:4]))], opts)
    return {"node": ca.Function("node", [xs, F, p, w], [xdot, integrand, f_lig, L, L_dot], opts),
            "dyn": ca.Function("dyn", [xs, F, p], [xdot], opts),
            "moment": ca.Function("robot_moment", [xs, F], [moment]),
            "forces_for": ca.Function("forces_for", [xs, qdd_des, p],
                                      [ca.mtimes(B.T, ca.solve(ca.mtimes(B, B.T), r))], opts)}


def _scales(n_d: int, n_lig: int, n_F: int, fs: float):
    """(sx, sy): the scales of the states X = sx X_s (δ2 in mm) and of the lifted node outputs
    Y = sy Y_s = [ẋ; cost integrand; f_lig; l; l̇] (forces in units of ``fs``)."""
    sx = np.r_[np.ones(4), np.full(n_d, 1e-3)]
    sy = np.r_[np.ones(2), np.full(2, 10.0), np.full(n_d, 1e-3), 1.0, np.full(n_lig, fs), np.ones(n_F), np.full(n_F, 0.05)]
    return sx, sy


def _dyn_from_node(f_node: ca.Function) -> ca.Function:
    """'dyn' (x, F, p) -> ẋ from a 'node' function (its first output; the weights do not enter ẋ)."""
    x, F, p = (ca.MX.sym(n, f_node.sparsity_in(i)) for i, n in enumerate(("x", "F", "p")))
    return ca.Function("dyn", [x, F, p], [f_node(x, F, p, ca.DM.zeros(f_node.sparsity_in(3)))[0]])


def node_function_set(model, platform, settings: CollocationSettings) -> dict:
    """The per-node functions a CollocationProblem on ``model`` uses, built symbolically (SX): 'node',
    'dyn', 'moment', 'forces_for' (of the NLP's smoothed model, see _node_functions), 'lift' (the
    scaled node outputs Y_s of the scaled node variables v = [x_s; F_s], (v, p, w) -> y_s),
    'lift_jac' (v, p, w) -> ∂y_s/∂v, 'lift_hes' (v, p, w, ν) -> ∇²_v (νᵀ y_s), and 'check' (the
    exact model's check function). What is compiled into C by optimize.collocation_compiled."""
    s = settings
    smooth = smoothed_model(model, s.ligament_smoothing)
    f_plat, _, _ = _platform_functions(platform)
    n_lig, n_F = len(model.ligament_names), int(f_plat.size1_out(0))
    n_d = n_lig if s.ligament_states else 0
    nx, n_w = 4 + n_d, len(element_names(smooth))
    sx, sy = _scales(n_d, n_lig, n_F, float(s.force_scale_N))
    fun = dict(_node_functions(smooth, f_plat, nx, n_d, n_w))
    v = ca.SX.sym("v", nx + n_F)
    P, W, nu = ca.SX.sym("p", len(model.p_nominal)), ca.SX.sym("w", n_w), ca.SX.sym("nu", len(sy))
    y = ca.vertcat(*fun["node"](v[:nx] * ca.DM(sx), v[nx:] * s.force_scale_N, P, W)) / ca.DM(sy)
    fun["lift"] = ca.Function("node_scaled", [v, P, W], [y], {"cse": True})
    fun["lift_jac"] = ca.Function("jac_node_scaled", [v, P, W], [ca.jacobian(y, v)], {"cse": True})
    fun["lift_hes"] = ca.Function("hes_node_scaled", [v, P, W, nu], [ca.hessian(ca.dot(nu, y), v)[0]], {"cse": True})
    fun["check"] = _node_functions(model, f_plat, nx, n_d, n_w, check_only=True)
    return fun


def ipopt_options(settings: CollocationSettings, tol: float, warm: bool = False) -> dict:
    """Ipopt's options of a collocation solve (cold, or warm from the previous solution)."""
    ipopt = {"print_level": 0, "sb": "yes", "tol": tol, "max_iter": settings.max_iter, "mu_strategy": "adaptive"}
    if warm:  # start the barrier near the previous solution's instead of at 0.1
        ipopt.update(warm_start_init_point="yes", mu_init=1e-5, warm_start_bound_push=1e-6,
                     warm_start_mult_bound_push=1e-6, warm_start_slack_bound_push=1e-6,
                     # MUMPS orders the KKT matrix anew at every solve; AMD's ordering is the cheaper
                     # one for a re-solve of a few iterations (N = 100: ~20 ms of ~0.3 s, the same
                     # iteration counts; a cold solve gains nothing from it)
                     mumps_pivot_order=0)
    if settings.hessian == "limited-memory":
        ipopt["hessian_approximation"] = "limited-memory"
    return ipopt


class CollocationProblem:
    """A collocation NLP for one exercise structure (number and timing of waypoints, cyclic or not,
    hold), built once; ``solve`` re-solves for new waypoint values, limits, weights and model
    parameters, warm-started from the previous solution."""

    def __init__(self, model, platform, exercise: Exercise, settings: CollocationSettings = CollocationSettings(), *,
                 nodes: Mapping[str, ca.Function] | None = None, map_parallelization: tuple = ()):
        """``nodes``: the per-node functions of ``node_function_set`` (e.g. compiled ones, see
        optimize.collocation_compiled) instead of building them here; the same NLP.
        ``map_parallelization``: casadi ``Function.map``'s (parallelization, max threads) for the
        per-node functions, e.g. ("openmp", 2) in generated code; default serial."""
        self._map_par = tuple(map_parallelization)
        s = settings
        # the NLP sees the smooth ligament law (see CollocationSettings.ligament_smoothing); results are
        # re-evaluated with the exact one (CollocationResult.stats["exact_law"])
        self.model_exact = model
        model = smoothed_model(model, s.ligament_smoothing)
        self.model, self.platform, self.exercise, self.settings = model, platform, exercise, settings
        N = s.n_intervals
        n_lig = len(model.ligament_names)
        f_rhs = model.f_rhs_passive  # (x = [q, q̇, δ2], w_ext, p) -> (ẋ, f_lig, f_mus)
        if int(f_rhs.size1_in(0)) != 4 + n_lig:
            raise AnkleRehabError(f"model.f_rhs_passive: state size {f_rhs.size1_in(0)}, expected 4 + {n_lig} ligaments")
        n_d = n_lig if s.ligament_states else 0
        nx = 4 + n_d
        f_plat, self._lmin, self._lmax = _platform_functions(platform)
        n_F = int(f_plat.size1_out(0))
        self.names = element_names(model)
        self.nx, self.n_F, self.n_lig, self.n_delta = nx, n_F, n_lig, n_d
        # variable scales: X = sx * X_s, F = force_scale * U_s (δ2 in mm)
        fs = float(s.force_scale_N)
        self._sx, self._sy = _scales(n_d, n_lig, n_F, fs)

        # one SX function per node: dynamics, cost integrand, ligament forces, actuator lengths
        self._nodes = nodes
        fun = _node_functions(model, f_plat, nx, n_d, len(self.names)) if nodes is None else nodes
        self.f_node, self.f_moment, self.f_forces_for = fun["node"], fun["moment"], fun["forces_for"]
        self.f_dyn = fun["dyn"] if "dyn" in fun else _dyn_from_node(fun["node"])
        self._exact_args = (f_plat, nx, n_d, len(self.names))

        opti = ca.Opti()
        self.opti = opti
        Xs = opti.variable(nx, N + 1)
        Us = opti.variable(n_F, N + 1)
        SX_ = ca.repmat(ca.DM(self._sx), 1, N + 1)
        X, U = Xs * SX_, fs * Us
        self.Xs, self.Us, self.X, self.U = Xs, Us, X, U
        if s.free_time:
            T = opti.variable()
            opti.subject_to(opti.bounded(s.duration_bounds_s[0], T, s.duration_bounds_s[1]))
        else:
            T = opti.parameter()
        self.T = T
        h = T / N
        P = opti.parameter(len(model.p_nominal))
        Wt = opti.parameter(len(self.names))
        n_wp = len(exercise.waypoints)
        WP = opti.parameter(2, n_wp)
        v_max, a_max, j_max, F_max, v_act = (opti.parameter() for _ in range(5))
        lig_max = opti.parameter(n_lig) if n_lig else None
        q_lo, q_hi = opti.parameter(2), opti.parameter(2)
        self.par = dict(P=P, W=Wt, WP=WP, v_max=v_max, a_max=a_max, j_max=j_max, F_max=F_max, v_act=v_act,
                        lig_max=lig_max, q_lo=q_lo, q_hi=q_hi)
        self.actuator_speed_max_default = float(platform.geometry.speed_max)

        # Lifted node outputs Y = [ẋ; cost integrand; f_lig; l; l̇] (scaled by sy), Y == node(X, U): the
        # model enters the NLP only through these rows, whose derivatives come from one SX Jacobian
        # and Hessian per node (see _lift); everything else is linear or quadratic in (X, U, Y).
        self._lifts = []
        ny = len(self._sy)
        Ys = opti.variable(ny, N + 1)
        Y = Ys * ca.repmat(ca.DM(self._sy), 1, N + 1)
        self.Ys = Ys
        iL = nx + 1 + n_lig  # first row of the actuator lengths, then their velocities
        Xdot, c_node, t_node = Y[0:nx, :], Y[nx, :], Y[nx + 1:iL, :]
        L_node, Ld_node = Y[iL:iL + n_F, :], Y[iL + n_F:, :]
        g_node = self._scaled(self.f_node, ny) if nodes is None else nodes["lift"]
        self._lift_later = [(g_node, ca.vertcat(Xs, Us), Ys,
                             [ca.repmat(P, 1, N + 1), ca.repmat(Wt, 1, N + 1)])]
        inv_sx = ca.repmat(ca.DM(1 / self._sx), 1, N)  # defects in the variables' units
        acc = Xdot[2:4, :]
        if s.scheme == "trapezoidal":
            self.defects = (X[:, 1:] - X[:, :-1] - h / 2 * (Xdot[:, 1:] + Xdot[:, :-1])) * inv_sx
            opti.subject_to(self.defects == 0)
            quad = lambda row, _mid=None: h * (ca.sum2(row) - (row[:, 0] + row[:, -1]) / 2)  # noqa: E731
            acc_seq, h_seq = acc, h
            X_pts, L_pts, Ld_pts, t_pts, U_pts = X, L_node, Ld_node, t_node, Us
        else:
            # Midpoints carry the full node output (dynamics, integrand, tensions, lengths): the cost is
            # Simpson's rule and every path limit holds at the midpoints too. With the model and the
            # limits at the nodes only, the optimum hides its motion between the nodes (seen: node
            # velocities at the limit, alternating sign, and a third of the trapezoidal cost).
            Xms = opti.variable(nx, N)
            Ums = opti.variable(n_F, N)
            Xm, Um = Xms * ca.repmat(ca.DM(self._sx), 1, N), fs * Ums
            self.Xms, self.Ums, self.Xm, self.Um = Xms, Ums, Xm, Um
            Yms = opti.variable(ny, N)
            self.Yms = Yms
            Ym = Yms * ca.repmat(ca.DM(self._sy), 1, N)
            Xmdot, c_mid = Ym[0:nx, :], Ym[nx, :]
            self._lift_later.append((g_node, ca.vertcat(Xms, Ums), Yms,
                                     [ca.repmat(P, 1, N), ca.repmat(Wt, 1, N)]))
            self.defects = ca.vertcat(
                (Xm - (X[:, 1:] + X[:, :-1]) / 2 - h / 8 * (Xdot[:, :-1] - Xdot[:, 1:])) * inv_sx,
                (X[:, 1:] - X[:, :-1] - h / 6 * (Xdot[:, :-1] + 4 * Xmdot + Xdot[:, 1:])) * inv_sx)
            opti.subject_to(self.defects == 0)
            quad = lambda row, mid: h / 6 * (ca.sum2(row[:, :-1] + row[:, 1:]) + 4 * ca.sum2(mid))  # noqa: E731
            acc_m = Xmdot[2:4, :]
            acc_seq = ca.horzcat(*[c for k in range(N) for c in (acc[:, k], acc_m[:, k])], acc[:, N])
            h_seq = h / 2
            X_pts, L_pts = ca.horzcat(X, Xm), ca.horzcat(L_node, Ym[iL:iL + n_F, :])
            Ld_pts = ca.horzcat(Ld_node, Ym[iL + n_F:, :])
            t_pts, U_pts = ca.horzcat(t_node, Ym[nx + 1:iL, :]), ca.horzcat(Us, Ums)
        jerk = (acc_seq[:, 1:] - acc_seq[:, :-1]) / h_seq
        F2 = ca.sum1(U**2)
        cost = quad(c_node, None if s.scheme == "trapezoidal" else c_mid) + s.weight_jerk * h_seq * ca.sumsqr(jerk) \
            + s.weight_force * quad(F2, None if s.scheme == "trapezoidal" else ca.sum1(Um**2))
        if s.free_time and s.weight_time:
            cost = cost + s.weight_time * T
        opti.minimize(cost)
        self.cost_expr = cost
        self.acc, self.ligament_forces, self.lengths = acc, t_node, L_node

        # limits (at the nodes, and the midpoints of Hermite-Simpson), each row scaled to O(1)
        n_pts = int(X_pts.shape[1])
        opti.subject_to(opti.bounded(ca.vec(ca.repmat(q_lo, 1, n_pts)), ca.vec(X_pts[0:2, :]),
                                     ca.vec(ca.repmat(q_hi, 1, n_pts))))
        opti.subject_to(opti.bounded(-1, ca.vec(X_pts[2:4, :]) / v_max, 1))
        opti.subject_to(opti.bounded(-1, ca.vec(acc_seq) / a_max, 1))
        opti.subject_to(opti.bounded(-1, ca.vec(jerk) / j_max, 1))
        opti.subject_to(opti.bounded(-F_max / fs, ca.vec(U_pts), F_max / fs))
        opti.subject_to(opti.bounded(ca.vec(ca.repmat(ca.DM(self._lmin), 1, n_pts)), ca.vec(L_pts),
                                     ca.vec(ca.repmat(ca.DM(self._lmax), 1, n_pts))))
        opti.subject_to(opti.bounded(-1, ca.vec(Ld_pts) / v_act, 1))  # the actuators' top speed
        if n_lig:  # on the smooth law's tension, which is never below the exact one at the same state
            opti.subject_to(ca.vec(t_pts) / fs <= ca.vec(ca.repmat(lig_max, 1, n_pts)) / fs)

        # boundary conditions and waypoints
        self.wp_nodes = [int(round(f * N)) for f, _ in exercise.waypoints]
        if len(set(self.wp_nodes)) != len(self.wp_nodes):
            raise AnkleRehabError(f"exercise: {n_wp} waypoints need more than {N} intervals")
        hold = exercise.hold_fraction > 0
        first = int(round((1 - exercise.hold_fraction) * N)) if hold else N
        if hold and not 0 < first < N:
            raise AnkleRehabError(f"exercise: hold_fraction = {exercise.hold_fraction} leaves no move or no hold "
                                  f"interval with {N} intervals")
        implied_end = exercise.cyclic or (hold and s.scheme == "trapezoidal")  # q_N follows from other rows
        for k, node in enumerate(self.wp_nodes):
            if implied_end and node == N:
                continue
            opti.subject_to(Xs[0:2, node] == WP[:, k])
        if exercise.cyclic:
            # periodic q, q̇. Not δ2: with the one-sided relaxation (5.6) a negative δ2 never relaxes,
            # so a periodic δ2 is undetermined (singular KKT; seen: Ipopt drifting to δ2 = -0.5 m)
            opti.subject_to(Xs[0:4, N] == Xs[0:4, 0])
        else:
            opti.subject_to(Xs[2:4, 0] == 0)
            opti.subject_to(Xs[2:4, first:] == 0)  # at rest at the end (through the hold)
        if n_d:  # the patient starts relaxed (also in a cycle: its first repetition)
            opti.subject_to(Xs[4:, 0] == 0)
        if hold:
            # Only independent rows (duplicated or implied equality rows make the KKT matrix singular):
            # with q̇ = 0 at the nodes the trapezoidal q-defects keep q at the hold pose by themselves;
            # Hermite-Simpson's involve the midpoint q̇, so q is fixed at every hold node there.
            last = first + 1 if s.scheme == "trapezoidal" else N
            for node in range(first, last):
                opti.subject_to(Xs[0:2, node] == WP[:, n_wp - 1])

        # the rows before the lifts, as their own expression: the Jacobian of a slice of the whole g
        # would differentiate through the lifted model functions too (impossible for compiled ones)
        self._g_rest = opti.g
        for lift in self._lift_later:  # last: _derivatives relies on these rows closing g
            self._lift(*lift)
        self._derivatives()
        self._set_solver(s.ipopt_tol)
        self._last = None

    def _scaled(self, f, ny):
        """f (x, F, *par) -> (y, ...) as a function of the scaled variables v = [x_s; F_s] returning
        the scaled y (its first ``ny`` outputs stacked, divided by sy)."""
        nv = self.nx + self.n_F
        v = ca.SX.sym("v", nv)
        par = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(2, f.n_in())]
        x = v[:self.nx] * ca.DM(self._sx)
        F = v[self.nx:] * self.settings.force_scale_N
        y = ca.vertcat(*f.call([x, F, *par]))[:ny] / ca.DM(self._sy[:ny])
        return ca.Function(f.name() + "_scaled", [v, *par], [y], {"cse": True})

    def _lift(self, g, V, Ys, par):
        """Add the rows vec(Y_s) - vec(g(V, par)) = 0 and remember what _derivatives needs."""
        M = int(V.shape[1])
        rows_before = int(self.opti.g.shape[0]) if self.opti.g is not None and self.opti.g.numel() else 0
        self.opti.subject_to(ca.vec(Ys) - ca.vec(g.map(M, *self._map_par)(V, *par)) == 0)
        self._lifts.append((g, V, Ys, par, M, rows_before))

    def _derivatives(self):
        """Ipopt's constraint Jacobian and Lagrangian Hessian with the model's part from one SX
        Jacobian / Hessian per node (block diagonal), the rest by CasADi's MX AD: the MX AD of the
        mapped 50 k-instruction model function is ~20x slower per iteration than this."""
        o = self.opti
        z, g, pp = o.x, o.g, o.p
        n_rest = self._lifts[0][5]
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", g.shape[0])
        g_rest = self._g_rest
        assert int(g_rest.shape[0]) == n_rest
        jac_parts = [ca.jacobian(g_rest, z)]
        H = ca.hessian(lam_f * o.f + ca.dot(lam_g[:n_rest], g_rest), z)[0]
        const = lambda e: ca.DM(ca.Function("c", [z, pp], [e])(0, 0))  # noqa: E731  (selection matrices)
        derivs = {}  # one SX Jacobian/Hessian per node function (Hermite-Simpson's midpoints share it)
        for g_k, V, Ys, par, M, r0 in self._lifts:
            nv, ny = int(V.shape[0]), int(Ys.shape[0])
            Perm = const(ca.jacobian(ca.vec(V), z))  # z -> [v_0; v_1; ...]
            Sel = const(ca.jacobian(ca.vec(Ys), z))
            if self._nodes is not None:
                derivs[id(g_k)] = (self._nodes["lift_jac"], self._nodes["lift_hes"])
            if id(g_k) not in derivs:
                v = ca.SX.sym("v", nv)
                psyms = [ca.SX.sym("p%d" % i, g_k.sparsity_in(i + 1)) for i in range(len(par))]
                nu = ca.SX.sym("nu", ny)
                yk = g_k(v, *psyms)
                derivs[id(g_k)] = (
                    ca.Function("jac_" + g_k.name(), [v, *psyms], [ca.jacobian(yk, v)], {"cse": True}),
                    ca.Function("hes_" + g_k.name(), [v, *psyms, nu], [ca.hessian(ca.dot(nu, yk), v)[0]], {"cse": True}))
            f_jac, f_hes = derivs[id(g_k)]
            Vv = ca.reshape(ca.mtimes(Perm, z), nv, M)
            Jb = f_jac.map(M, *self._map_par)(Vv, *par)
            nu_all = ca.reshape(lam_g[r0:r0 + ny * M], ny, M)
            Hb = f_hes.map(M, *self._map_par)(Vv, *par, nu_all)
            Jbd = ca.diagcat(*[Jb[:, k * nv:(k + 1) * nv] for k in range(M)])
            Hbd = ca.diagcat(*[Hb[:, k * nv:(k + 1) * nv] for k in range(M)])
            jac_parts.append(Sel - ca.mtimes(Jbd, Perm))
            H = H - ca.mtimes([Perm.T, Hbd, Perm])
        self._jac_g = ca.Function("nlp_jac_g", [z, pp], [g, ca.vertcat(*jac_parts)], ["x", "p"], ["g", "jac_g_x"])
        self._hess_lag = ca.Function("nlp_hess_l", [z, pp, lam_f, lam_g], [ca.triu(H)],
                                     ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def _set_solver(self, tol: float, warm: bool = False) -> None:
        s = self.settings
        ipopt = ipopt_options(s, tol, warm)
        self._solver_mode = (tol, warm)
        self.opti.solver("ipopt", {"expand": s.expand, "print_time": False, "jac_g": self._jac_g,
                                   "hess_lag": self._hess_lag}, ipopt)

    # -- solving -----------------------------------------------------------------------------------
    def actuator_speed(self, limits: Limits) -> float:
        """The actuator speed limit a solve uses (m/s): the limits' own or the platform's top speed."""
        v = limits.actuator_speed_max_m_s
        return self.actuator_speed_max_default if v is None else float(v)

    def _set_parameters(self, exercise, limits, weights, p, duration_s):
        for name, value in self._parameter_values(exercise, limits, weights, p, duration_s):
            self.opti.set_value(self.T if name == "T" else self.par[name], value)

    def _parameter_values(self, exercise, limits, weights, p, duration_s) -> list:
        """[(name of the NLP parameter in ``par``, or "T" for a fixed duration, value)] of a solve,
        checked (waypoints in the range of ``limits``)."""
        m = self.model
        out = []
        limits.check(m)
        lo, hi = limits.range(m)
        pts = exercise.points
        for k, pt in enumerate(pts):
            for i, name in enumerate(("theta_a", "theta_s")):
                if not lo[i] <= pt[i] <= hi[i]:
                    raise ModelRangeError(
                        f"waypoint {k}: {name} = {math.degrees(pt[i]):.2f} deg is outside the allowed range "
                        f"[{math.degrees(lo[i]):.1f}, {math.degrees(hi[i]):.1f}] deg")
        out += [("P", m.p_nominal if p is None else np.asarray(p, float)), ("W", weight_vector(m, weights)),
                ("WP", pts.T), ("v_max", limits.velocity_max_rad_s), ("a_max", limits.acceleration_max_rad_s2),
                ("j_max", limits.jerk_max_rad_s3), ("F_max", limits.actuator_force_max_N),
                # 1 % margin: the limit holds at the nodes, the plan is resampled between them
                ("v_act", 0.99 * self.actuator_speed(limits))]
        if self.n_lig:
            out.append(("lig_max", [limits.ligament_force_max_N.get(n, NO_LIMIT) for n in m.ligament_names]))
        out += [("q_lo", lo), ("q_hi", hi)]
        if not self.settings.free_time:
            out.append(("T", duration_s))
        return out

    def initial_guess(self, exercise: Exercise | None = None, p=None):
        """(X (nx x N+1), F (n_F x N+1)) of the cold start: minimum-jerk q between the waypoints,
        relaxed ligaments (δ2 = 0) and the actuator forces that make the model follow that motion
        (the quasi-static holding moment plus inertia, minimum-norm over the four actuators)."""
        ex = self.exercise if exercise is None else exercise
        N = self.settings.n_intervals
        q, qd, qdd = _min_jerk(ex, N, ex.duration_s)
        X0 = np.zeros((self.nx, N + 1))
        X0[0:2], X0[2:4] = q.T, qd.T
        pv = self.model.p_nominal if p is None else np.asarray(p, float)
        F0 = np.asarray(self.f_forces_for.map(N + 1)(X0, qdd.T, np.repeat(pv[:, None], N + 1, axis=1)))
        return X0, F0

    def _guess_values(self, exercise, p) -> list:
        """[(variable, value)] of the cold start in the variables' scaled units, lifted outputs
        evaluated at the guess (so the lifting rows hold exactly)."""
        wv = np.asarray(self.opti.value(self.par["W"], self.opti.value_parameters())).ravel()
        lifts = [(g_k, "Ys" if Ys is self.Ys else "Yms", M, len(par)) for g_k, _, Ys, par, M, _ in self._lifts]
        return [(getattr(self, name), value) for name, value in self._guess_by_name(exercise, p, wv, lifts)]

    def _guess_by_name(self, exercise, p, wv, lifts) -> list:
        """[(name of the variable attribute, value)] of the cold start (see _guess_values); ``lifts``:
        [(lift function, "Ys" or "Yms", number of points, number of its parameters)]."""
        s = self.settings
        X0, F0 = self.initial_guess(exercise, p)
        sx, fs = self._sx[:, None], s.force_scale_N
        pv = self.model.p_nominal if p is None else np.asarray(p, float)
        V0 = np.vstack([X0 / sx, F0 / fs])
        out = [("Xs", X0 / sx), ("Us", F0 / fs)]
        if s.scheme == "hermite-simpson":
            Vm = (V0[:, 1:] + V0[:, :-1]) / 2
            out += [("Xms", Vm[:self.nx]), ("Ums", Vm[self.nx:])]
        for g_k, name, M, n_par in lifts:
            V = V0 if name == "Ys" else Vm
            pars = [np.repeat(pv[:, None], M, 1), np.repeat(wv[:, None], M, 1)][:n_par]
            out.append((name, np.asarray(g_k.map(M)(V, *pars))))
        if s.free_time:
            out.append(("T", exercise.duration_s))
        return out

    def _initial_guess(self, exercise, p):
        for var, val in self._guess_values(exercise, p):
            self.opti.set_initial(var, val)

    def guess_cost(self, exercise: Exercise | None = None, p=None) -> float:
        """The cost of the initial-guess trajectory under the parameters set last (the reference
        a plan's optimised cost is compared with)."""
        ex = self.exercise if exercise is None else exercise
        sub = [var == val for var, val in self._guess_values(ex, p)]
        return float(self.opti.value(self.cost_expr, sub + self.opti.value_parameters()))

    #: called as progress(iteration, objective, constraint violation) at each Ipopt iteration (None: quiet)
    progress = None

    def _check_solve_arguments(self, exercise, weights, limits):
        """(exercise, weights) of a solve: the problem's exercise by default, same structure checked and
        reachable within ``limits`` (:func:`check_reachable`); Table 6.3's weights of this model's
        elements by default."""
        ex = self.exercise if exercise is None else exercise
        if len(ex.waypoints) != len(self.exercise.waypoints) or ex.cyclic != self.exercise.cyclic \
                or ex.hold_fraction != self.exercise.hold_fraction \
                or [w[0] for w in ex.waypoints] != [w[0] for w in self.exercise.waypoints]:
            raise AnkleRehabError("exercise: a different structure (waypoint count/timing, cyclic, hold) needs a new "
                                  "CollocationProblem; only the waypoint values and the duration can change")
        check_reachable(ex, limits, self.settings.free_time, self.settings.duration_bounds_s)
        if weights is None:
            from optimize.spline_problem import TABLE_6_3_WEIGHTS  # noqa: PLC0415
            weights = {k: v for k, v in TABLE_6_3_WEIGHTS.items() if k in self.names}
        return ex, weights

    def solve(self, exercise: Exercise | None = None, limits: Limits = Limits(), weights: Mapping[str, float] | None = None,
              p=None, warm_start: bool = True) -> CollocationResult:
        ex, weights = self._check_solve_arguments(exercise, weights, limits)
        self._set_parameters(ex, limits, weights, p, ex.duration_s)
        warm = bool(warm_start and self._last is not None)
        if self._solver_mode[1] != warm:
            self._set_solver(self._solver_mode[0], warm)
        if warm:
            self.opti.set_initial(self._last.value_variables())
            self.opti.set_initial(self.opti.lam_g, self._last.value(self.opti.lam_g))
        else:
            self._initial_guess(ex, p)
        if self.progress is not None:
            o, report = self.opti, self.progress
            o.callback(lambda i: report(int(i), float(o.debug.value(o.f)), math.nan))  # (violation: not at hand)
        else:
            self.opti.callback()
        t0 = time.perf_counter()
        try:
            sol = self.opti.solve()
            ok_call = True
        except RuntimeError:
            sol = self.opti.debug
            ok_call = False
        elapsed = time.perf_counter() - t0
        st = self.opti.stats()
        status = str(st.get("return_status", "unknown"))
        ok = ok_call and bool(st.get("success", False)) and status in SUCCESS_STATUSES
        if ok:
            self._last = sol
        val = lambda e, n: np.asarray(sol.value(e)).reshape(n, -1).T  # noqa: E731
        X, U = val(self.X, self.nx), val(self.U, self.n_F)
        T = float(sol.value(self.T))
        hs = self.settings.scheme == "hermite-simpson"
        Xm, Um = (val(self.Xm, self.nx), val(self.Um, self.n_F)) if hs else (None, None)
        pv = self.model.p_nominal if p is None else np.asarray(p, float)
        wv = np.asarray(self.opti.value(self.par["W"], self.opti.value_parameters())).ravel()
        return self._result(status, ok, int(st.get("iter_count", -1)), elapsed, float(st.get("t_wall_total", elapsed)),
                            warm, limits, X, U, T, Xm, Um, float(sol.value(self.cost_expr)), self.guess_cost(ex, p), pv, wv)

    def _result(self, status, ok, iterations, elapsed, t_wall, warm, limits, X, U, T, Xm, Um, cost, cost_initial,
                pv, wv) -> CollocationResult:
        stats = {"solver": "ipopt", "return_status": status, "iterations": iterations,
                 "success": ok, "scheme": self.settings.scheme, "n_intervals": self.settings.n_intervals,
                 "ligament_states": self.settings.ligament_states, "warm_start": warm,
                 "actuator_speed_max_m_s": self.actuator_speed(limits),
                 "t_wall_total_s": t_wall, "compiled": bool(getattr(self, "compiled", False)),
                 "exact_law": self._exact_law_check(X, U, T, pv, wv)}
        return CollocationResult(status, ok, np.linspace(0, T, self.settings.n_intervals + 1), X, U,
                                 cost, iterations, elapsed, T, stats,
                                 forces_mid=Um, cost_initial=cost_initial, x_mid=Xm)

    def _delta2_integrator(self, sub: int):
        """(δ2(0), q_k, q_k+1, q̇_k, q̇_k+1 (each 2 x N), h, p) -> δ2 at nodes 1..N (n_δ x N) of the
        exact model along the cubic Hermite q(t) through the nodes: ``sub`` RK4 steps per interval."""
        cache = self.__dict__.setdefault("_d2_int", {})
        if sub in cache:
            return cache[sub]
        check = self._exact_check_function()
        dyn = lambda x, F, p: check(x, F, ca.DM.zeros(2), p, ca.DM.zeros(len(self.names)))[0]  # noqa: E731
        d0, h, P = ca.MX.sym("d0", self.n_delta), ca.MX.sym("h"), ca.MX.sym("p", len(self.model.p_nominal))
        q0, q1, v0, v1 = (ca.MX.sym(n, 2) for n in ("q0", "q1", "v0", "v1"))
        zero_F = ca.DM.zeros(self.n_F)

        def f(s, d):  # δ2 rates at s in [0, 1] of the interval (they do not depend on the forces)
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
            d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
            q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
            v = (d00 * q0 + d01 * q1) / h + d10 * v0 + d11 * v1
            return dyn(ca.vertcat(q, v, d), zero_F, P)[4:]
        d, ds = d0, 1.0 / sub
        for i in range(sub):
            s0 = i * ds
            k1 = f(s0, d)
            k2 = f(s0 + ds / 2, d + h * ds / 2 * k1)
            k3 = f(s0 + ds / 2, d + h * ds / 2 * k2)
            k4 = f(s0 + ds, d + h * ds * k3)
            d = d + h * ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        step = ca.Function("delta2_step", [d0, q0, q1, v0, v1, h, P], [d])
        cache[sub] = step.mapaccum("delta2_exact", self.settings.n_intervals, [0], [0])
        return cache[sub]

    def _exact_check_function(self):
        """The exact model's node check function, built on first use."""
        if "_exact_fn" not in self.__dict__ and self._nodes is not None:
            self._exact_fn = self._nodes["check"]
        if "_exact_fn" not in self.__dict__:
            self._exact_fn = _node_functions(self.model_exact, *self._exact_args, check_only=True)
        return self._exact_fn

    def _exact_law_check(self, X, U, T, p, w) -> dict:
        """The planned motion re-evaluated with the exact ligament law (model_exact): the robot executes
        q(t), so the ligament states δ2 are re-integrated along it with the exact law (RK4 on the cubic
        Hermite q(t) through the nodes, 20 steps per interval), then the tensions, the cost integrand
        (the physical part of the cost) and the smallest change of the actuator forces that makes the
        exact model produce the planned q̈ follow; each is compared with the NLP's value at the nodes."""
        M, N = X.shape[0], self.settings.n_intervals
        P, W = np.repeat(p[:, None], M, 1), np.repeat(w[:, None], M, 1)
        h = T / N
        check = self._exact_check_function().map(M)
        Xe = X.copy()
        if self.n_delta:
            sub = max(int(math.ceil(h / 0.01)), 2)  # RK4 steps <= 10 ms; δ2 relaxes in >= 0.1 s
            d = self._delta2_integrator(sub)(X[0, 4:], X[:-1, 0:2].T, X[1:, 0:2].T, X[:-1, 2:4].T, X[1:, 2:4].T, h, p)
            Xe[1:, 4:] = np.asarray(d).T
        xd, c, t_n, _, _ = (np.asarray(v) for v in self.f_node.map(M)(X.T, U.T, P, W))
        # dF: the smallest change of the planned forces that makes the exact model follow the planned q̈
        _, c_e, t_e, dF = (np.asarray(v) for v in check(Xe.T, U.T, xd[2:4], P, W))
        trap = lambda row: h * (np.sum(row) - (row[0] + row[-1]) / 2)  # noqa: E731
        smooth = 0.0 if self.model is self.model_exact else float(self.settings.ligament_smoothing)
        smooth = getattr(self, "_nlp_smoothing", smooth)  # a problem without the smoothed model object
        return {"ligament_smoothing": smooth,
                "tension_cost_nlp": float(trap(c.ravel())), "tension_cost_exact": float(trap(c_e.ravel())),
                "tension_cost_rel_diff": float((trap(c_e.ravel()) - trap(c.ravel())) / max(abs(trap(c.ravel())), 1e-300)),
                "max_tension_N": float(np.max(t_e)) if t_e.size else 0.0,
                "max_tension_diff_N": float(np.max(np.abs(t_e - t_n))) if t_e.size else 0.0,
                "max_delta2_diff_mm": float(np.max(np.abs(Xe[:, 4:] - X[:, 4:]))) * 1e3 if self.n_delta else 0.0,
                "max_force_N": float(np.max(np.abs(U))),
                "max_force_diff_N": float(np.max(np.abs(dF)))}

    # -- sensitivity ------------------------------------------------------------------------------
    def sensitivity(self, parameter_names: Sequence[str], exercise: Exercise | None = None,
                    limits: Limits = Limits(), weights: Mapping[str, float] | None = None, active_tol: float = 1e-6):
        """(optimal q at the nodes (N+1) x 2, d q*/d p (N+1) x 2 x k) for the named model
        parameters, by the implicit function theorem on the KKT conditions at Ipopt's solution:
        [H Aᵀ; A 0] [dz; dλ] = -[∂∇L/∂p; ∂(g - bound)/∂p] over the equality and active
        inequality constraints, with exact second derivatives from CasADi. (casadi's own
        ``jacobian`` through the solver call needs a regular KKT matrix, which the many weakly active
        bounds of a collocation NLP do not give; this solves the same system in the least-squares
        sense.) The derivative is that of the NLP's optimum, i.e. with the smooth ligament law of
        ``CollocationSettings.ligament_smoothing``."""
        # the KKT conditions hold only to the solver tolerance: solve tightly for the derivative
        self._set_solver(min(self.settings.ipopt_tol, 1e-10))
        try:
            res = self.solve(exercise, limits, weights)
        finally:
            self._set_solver(self.settings.ipopt_tol)
        if not res.success:
            raise AnkleRehabError(f"sensitivity: the nominal solve did not converge ({res.status})")
        names = list(self.model.param_names)
        for n in parameter_names:
            if n not in names:
                raise AnkleRehabError(f"sensitivity: unknown model parameter {n!r}")
        idx = [names.index(n) for n in parameter_names]
        o, sol = self.opti, self._last
        z, g, P = o.x, o.g, self.par["P"]
        lam = ca.MX.sym("lam", g.shape[0])
        Lag = o.f + ca.dot(lam, g)
        grad = ca.gradient(Lag, z)
        lbg, ubg = o.lbg, o.ubg
        fun = ca.Function("kkt", [z, lam, o.p], [ca.hessian(Lag, z)[0], ca.jacobian(grad, P), ca.jacobian(g, z),
                                                  ca.jacobian(g, P), ca.jacobian(lbg, P), ca.jacobian(ubg, P), g, lbg, ubg])
        zv, lv, pv = sol.value(z), sol.value(o.lam_g), sol.value(o.p)
        H, Hp, A, Ap, Lp, Up, gv, lo, hi = (np.asarray(v, float) for v in fun(zv, lv, pv))
        lo, hi, gv, lv = lo.ravel(), hi.ravel(), gv.ravel(), np.atleast_1d(lv).ravel()
        eq = np.abs(hi - lo) <= 1e-12
        at_lo = ~eq & (np.abs(gv - lo) <= active_tol * (1 + np.abs(lo))) & (lv < -active_tol)
        at_hi = ~eq & (np.abs(gv - hi) <= active_tol * (1 + np.abs(hi))) & (lv > active_tol)
        act = eq | at_lo | at_hi
        bound_p = np.where(at_lo[:, None], Lp, Up)
        Aa, Ba = A[act], (Ap - bound_p)[act]
        nz, na = H.shape[0], Aa.shape[0]
        K = np.block([[H, Aa.T], [Aa, np.zeros((na, na))]])
        rhs = -np.vstack([Hp[:, idx], Ba[:, idx]])
        dz = np.linalg.lstsq(K, rhs, rcond=None)[0][:nz]
        # the q rows of X inside z
        Fq = ca.Function("q_of_z", [z], [ca.vec(self.Xs[0:2, :])])
        Jq = np.asarray(ca.Function("dq_dz", [z], [ca.jacobian(Fq(z), z)])(zv))
        n = self.settings.n_intervals + 1
        return res.q, (Jq @ dz).reshape(n, 2, len(idx))
