"""The thesis's key-point path optimisation (6.3.2) with Ipopt through CasADi.

Cost (6.20)-(6.22): C = ∫ [t; μ]ᵀ W [t; μ] dγ along the path, with t the steady-state tensions of
the force elements and μ = (|M_r,A|, |M_r,S|) the magnitudes of the ankle and subtalar reaction
moments, all from the core model's ``f_static`` at each pose (called symbolically: exact
derivatives, one definition). γ is the path length in the θa-θs plane in radians; the integral
uses the thesis's segments of uniform path length (midpoint rule on ``n_quadrature`` pieces).

Decision variables: the interior key points and the free coordinates of the end point. Constraints:
(6.23) key points inside the bounds (the model's anatomical range by default); (6.24) each interior
key point strictly closer to the end than the previous one; (6.25) every key point within δ of its
nominal (straight-line) position; the end point's free coordinates within ``end_tolerance``.

The NLP is built once (``SplinePathProblem``) and solved for any start, end, weights and model
parameter vector, which are NLP parameters.
"""
from __future__ import annotations

import hashlib
import inspect
import math
import time
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError, DataFileError, ModelRangeError
from biomech import muscle
from optimize import spline

MU_ANKLE, MU_SUBTALAR = "mu_A", "mu_S"

# Thesis Table 6.3 (exact): W on ATaFL, CFL, LTaCL, PTaFL (1/N^2) and the two reaction moments (1/(Nm)^2)
TABLE_6_3_WEIGHTS = MappingProxyType({
    "ATaFL": (1 / 300) ** 2, "CFL": (1 / 600) ** 2, "LTaCL": (1 / 300) ** 2, "PTaFL": (1 / 550) ** 2,
    MU_ANKLE: (1 / 10) ** 2, MU_SUBTALAR: (1 / 10) ** 2,
})
TABLE_6_3_START = (0.0, 0.0)
TABLE_6_3_END = (math.radians(40.0), math.radians(25.0))
THESIS_COST_RATIO = 0.6180 / 0.7846  # C_f / C_0 of Table 6.3

SUCCESS_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class SplineSettings:
    """Discretisation and the constraint settings that are not given in the thesis ([ASSUMPTION]s:
    Sec. 6.3 does not give them): δ of (6.25), the margin of (6.24), the quadrature size."""

    n_segments: int = 4
    end_free: tuple[bool, bool] = (False, True)  # thesis: only the subtalar end angle varies
    end_tolerance_rad: tuple[float, float] = (0.0, math.radians(5.0))
    proximity_rad: float | None = math.radians(20.0)  # δ_j of (6.25); None: not imposed
    progress_margin_rad2: float = 1e-6  # makes (6.24)'s strict inequality a usable constraint
    # [EXTENSION] adjacent key points at least this fraction of the nominal spacing apart: without
    # it key points can merge, which makes λ (and so the spline) degenerate; None: not imposed
    min_spacing_fraction: float | None = 0.25
    # "gauss": Gauss-Legendre in λ of (6.22), smooth in the key points, used by the optimiser;
    # "uniform_length": the thesis's midpoint rule on n_quadrature segments of equal path length.
    quadrature: str = "gauss"
    n_quadrature: int = 100  # uniform_length: segments of uniform path length (Sec. 6.3: ~100)
    n_sub: int = 16  # uniform_length: fine arc-length grid per key segment (γ and its inversion)
    gauss_sub: int = 2  # gauss: pieces per key segment
    gauss_nodes: int = 3  # gauss: nodes per piece (24 nodes in all: the costs agree with the
    # 100-segment thesis rule to ~0.1-1 %, and every node costs a full model statics evaluation)
    ipopt_tol: float = 1e-6
    max_iter: int = 300
    # "limited-memory": exact gradients with a quasi-Newton Hessian; with the full model it is ~7x
    # faster than "exact" (the exact Hessian of the statics costs ~40 gradients) for the same optimum
    hessian: str = "limited-memory"
    # quasi-Newton memory: Ipopt's default 6 takes ~66 iterations on Table 6.3, 20 takes ~31 (same optimum)
    lbfgs_history: int = 20
    # [EXTENSION] strain width of the smooth ligament slack/taut switch inside the NLP
    # (``AnkleModel.with_ligament_smoothing``; 0: the exact law). With the exact law the cost has a
    # kink wherever a ligament goes slack and Ipopt can cycle until its iteration limit (e.g. to
    # (-20, 10) or (-25, -20) deg); at 1e-3 those converge and the optimum's exact-law cost equals
    # the exact-law optimum to ~1e-5. Reported costs are always the exact law's.
    ligament_smoothing: float = 1e-3

    def __post_init__(self):
        if not isinstance(self.n_segments, int) or self.n_segments < 2:
            raise AnkleRehabError(f"segments = {self.n_segments!r}: need an integer >= 2 (the thesis uses 4)")
        if not (math.isfinite(self.ligament_smoothing) and self.ligament_smoothing >= 0):
            raise AnkleRehabError(f"ligament_smoothing = {self.ligament_smoothing!r}: need a finite strain width >= 0")
        if not isinstance(self.lbfgs_history, int) or self.lbfgs_history < 1:
            raise AnkleRehabError(f"lbfgs_history = {self.lbfgs_history!r}: need an integer >= 1")
        if self.hessian not in ("exact", "limited-memory"):
            raise AnkleRehabError(f"hessian = {self.hessian!r}: allowed 'exact', 'limited-memory'")
        if self.quadrature not in ("gauss", "uniform_length"):
            raise AnkleRehabError(f"quadrature = {self.quadrature!r}: allowed 'gauss', 'uniform_length'")
        if self.n_quadrature < 4:
            raise AnkleRehabError(f"n_quadrature = {self.n_quadrature}: need at least 4")
        if self.proximity_rad is not None and not self.proximity_rad > 0:
            raise AnkleRehabError(f"proximity_rad = {self.proximity_rad}: must be positive or None")


@dataclass(frozen=True)
class SplineResult:
    """Plain data: everything a report, a plot or a plan needs."""

    status: str
    success: bool
    keypoints_initial: np.ndarray
    keypoints: np.ndarray
    cost_initial: float
    cost_final: float
    iterations: int
    solve_time_s: float
    length_initial_rad: float
    length_final_rad: float
    weights: Mapping[str, float]
    stats: Mapping = field(default_factory=dict)

    @property
    def ratio(self) -> float:
        return self.cost_final / self.cost_initial

    @property
    def end_rad(self) -> np.ndarray:
        return self.keypoints[-1]

    def summary(self) -> dict:
        return {
            "status": self.status,
            "success": self.success,
            "cost_initial": self.cost_initial,
            "cost_final": self.cost_final,
            "ratio": self.ratio,
            "iterations": self.iterations,
            "solve_time_s": self.solve_time_s,
            "end_deg": np.degrees(self.end_rad).tolist(),
            "keypoints_deg": np.degrees(self.keypoints).tolist(),
            "length_initial_deg": math.degrees(self.length_initial_rad),
            "length_final_deg": math.degrees(self.length_final_rad),
        }


def element_names(model) -> tuple[str, ...]:
    """Names a weight may refer to: the ligaments, the muscles and the two reaction moments."""
    return tuple(model.ligament_names) + tuple(model.muscle_names) + (MU_ANKLE, MU_SUBTALAR)


def weight_vector(model, weights: Mapping[str, float], where: str = "weights") -> np.ndarray:
    """W's diagonal in the order of ``element_names``; unknown names and negative or non-finite
    weights are refused."""
    names = element_names(model)
    w = np.zeros(len(names))
    for key, val in weights.items():
        if key not in names:
            raise AnkleRehabError(f"{where}: unknown element {key!r}; allowed: {', '.join(names)}")
        try:
            v = float(val)
        except (TypeError, ValueError):
            raise AnkleRehabError(f"{where}: weight of {key!r} = {val!r} is not a number") from None
        if not math.isfinite(v) or v < 0:
            raise AnkleRehabError(f"{where}: weight of {key!r} = {val!r} is outside the allowed range [0, inf)")
        w[names.index(key)] = v
    if not np.any(w > 0):
        raise AnkleRehabError(f"{where}: all weights are zero; nothing to optimise")
    return w


#: A weights file (YAML or JSON): element name -> weight >= 0 (jsonschema; anklecore.schema). The names
#: and "not all zero" need the model: weight_vector.
WEIGHTS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "anklerehab weights file",
    "type": "object",
    "minProperties": 1,
    "propertyNames": {"type": "string", "pattern": "^[A-Za-z][A-Za-z0-9_]*$"},
    "additionalProperties": {"type": "number", "minimum": 0},
}


def load_weights_file(path, model=None) -> dict[str, float]:
    """The weights of a weights file (element name -> weight), checked against WEIGHTS_SCHEMA and,
    given a model, against its element names (:func:`weight_vector`). Errors name the file."""
    from anklecore import schema
    from anklecore.io import read_yaml

    data = read_yaml(path, "weights file")  # YAML reads JSON too
    if not isinstance(data, Mapping):
        raise DataFileError(f"{path}: expected a mapping element name -> weight, got {type(data).__name__}")
    schema.check(data, WEIGHTS_SCHEMA, str(path))
    weights = {str(k): float(v) for k, v in data.items()}
    if model is not None:
        weight_vector(model, weights, where=str(path))
    return weights


def cost_terms(t_lig, f_mus, M_a, M_s):
    """The squared terms [t²; f_mus²; |M_a|²; |M_s|²] of the path-cost integrand (6.20), which is
    their weighted sum w · terms (weights in the order of ``element_names``)."""
    return ca.vertcat(t_lig**2, f_mus**2, ca.sumsqr(M_a), ca.sumsqr(M_s))


def smoothed_model(model, width: float):
    """The model an NLP optimises on: ``model`` with the smooth ligament slack/taut switch of strain
    width ``width`` (``AnkleModel.with_ligament_smoothing``; 0: ``model`` itself). Stand-in models
    without that method (smooth laws of their own) are used as they are."""
    return model.with_ligament_smoothing(width) if width and hasattr(model, "with_ligament_smoothing") else model


def integrand_function(model) -> ca.Function:
    """(q, w, p) -> [t; μ]ᵀ W [t; μ] at one pose, one SX function around the model's ``f_static``
    (inlined), so the NLP maps one small scalar function instead of the six-output statics."""
    q = ca.SX.sym("q", 2)
    w = ca.SX.sym("w", len(element_names(model)))
    p = ca.SX.sym("p", len(model.p_nominal))
    t_lig, f_mus, _, _, M_a, M_s = model.f_static(q, p)
    terms = cost_terms(t_lig, f_mus, M_a, M_s)
    return ca.Function("path_cost_integrand", [q, w, p], [ca.dot(w, terms)], ["q", "w", "p"], ["c"])


def _ift_gradient(model, q, w, p, with_p: bool):
    """(terms, g): the integrand's terms [t; mu] (whose w-weighted sum is the integrand) and the
    exact gradient g of w . terms w.r.t. q (and p if ``with_p``), with the muscles' static
    equilibrium differentiated by the implicit function theorem.

    The integrand is c = E(q, w, p, F(x*)) with F the passive MTU forces at the normalised fibre
    lengths x* that solve r(q, p, x) = 0 (``muscle.equilibrium_residual`` at activation 0,
    l_ce_dot = 0). Then dc/dy = dE/dy + mu^T dr/dy with mu = -(dE/dx) / (dr/dx) (dr/dx is
    diagonal: each residual has its own x). x* comes from the model's own solver
    (``f_static_lce``); only its derivative is taken differently: reverse mode through the
    unrolled safeguarded Newton iterations sweeps all of them (a gradient cost ~7 integrands),
    this sweep sees one residual per muscle."""
    mus = model.muscle_parameters(p)
    x = ca.SX.sym("x_norm", model.n_mus)
    _, L_mus = model.f_lengths(q, p)
    forces, residuals, taut = [], [], []
    for m, (F_max, l_ts, l_opt, pen) in enumerate(mus):
        l_ce = x[m] * l_opt
        is_taut = L_mus[m] > l_ts + l_opt * ca.cos(pen)  # slack: force 0, as in the solver
        taut.append(is_taut)
        forces.append(ca.if_else(is_taut, muscle.tendon_force(L_mus[m], l_ce, F_max, l_ts, pen), 0.0))
        residuals.append(muscle.equilibrium_residual(L_mus[m], l_ce, 0.0, 0.0, F_max, l_opt, l_ts, pen) / F_max)
    F, r, taut = ca.vertcat(*forces), ca.vertcat(*residuals), ca.vertcat(*taut)
    t_lig, f_mus, _, _, M_a, M_s = model.f_static_given_f_mus(q, p, F)
    terms = cost_terms(t_lig, f_mus, M_a, M_s)
    y = ca.vertcat(q, p) if with_p else q
    n_y = y.numel()
    yx = ca.vertcat(y, x)
    gE = ca.gradient(ca.dot(w, terms), yx)
    Jr = ca.jacobian(r, yx)
    dr_dx = ca.diag(Jr[:, n_y:])
    # slack muscles: dE/dx = 0 exactly and dr/dx may vanish; their multiplier is 0
    mu = ca.if_else(taut, -gE[n_y:] / ca.fmin(dr_dx, -1e-300), 0.0)
    g = gE[:n_y] + ca.mtimes(Jr[:, :n_y].T, mu)
    x_star = model.f_static_lce(q, p) / ca.vertcat(*[l_opt for (_, _, l_opt, _) in mus])
    terms, g = ca.substitute([terms, g], [x], [x_star])
    return terms, g


def integrand_reverse_ift(model, f_point: ca.Function) -> ca.Function:
    """The reverse derivative of ``integrand_function(model)``, named and shaped as
    ``f_point.reverse(1)`` (``adj1_path_cost_integrand``), through ``_ift_gradient``. Same numbers
    as casadi's reverse mode to rounding (a test compares both)."""
    reference = f_point.reverse(1)
    args = reference.sx_in()
    q, w, p, adj_c = args[0], args[1], args[2], args[4]
    terms, g = _ift_gradient(model, q, w, p, with_p=True)
    outs = [adj_c * g[: q.numel()], adj_c * terms, adj_c * g[q.numel():]]
    outs = [ca.project(o, reference.sparsity_out(i)) for i, o in enumerate(outs)]
    return ca.Function(reference.name(), args, outs, reference.name_in(), reference.name_out(), {"cse": True})


def integrand_value_and_gradient(model) -> ca.Function:
    """(q, w, p) -> (c, dc/dq): the integrand and its exact q-gradient in one function (one muscle
    equilibrium solve for both), for the fused cost-and-gradient evaluation of the optimiser."""
    q = ca.SX.sym("q", 2)
    w = ca.SX.sym("w", len(element_names(model)))
    p = ca.SX.sym("p", len(model.p_nominal))
    terms, g = _ift_gradient(model, q, w, p, with_p=False)
    return ca.Function("path_cost_value_grad", [q, w, p], [ca.dot(w, terms), g], ["q", "w", "p"], ["c", "dc_dq"],
                       {"cse": True})


def _ift_applies(model) -> bool:
    """The IFT derivatives need muscles and the model's statics for given muscle forces
    (stand-in models have neither)."""
    return bool(len(model.muscle_names)) and getattr(model, "f_static_given_f_mus", None) is not None


def _ift_reverse(model, f_point):
    """The derivative option for compiling the integrand: the IFT reverse where it applies, else
    casadi's own reverse."""
    from anklecore.compiled import CustomDerivatives

    if not _ift_applies(model):
        return "reverse"

    # the key: the code that builds the derivative (f_point's own serialization covers the model)
    code = (inspect.getsource(_ift_gradient) + inspect.getsource(integrand_reverse_ift)).encode()
    return CustomDerivatives(hashlib.sha256(code).hexdigest()[:16], lambda: [integrand_reverse_ift(model, f_point)])


# the code the compiled integrands follow from, beside the model's data (a change compiles anew)
_INTEGRAND_SOURCES = ("optimize/spline_problem.py", "biomech/model.py", "biomech/ligament.py", "biomech/muscle.py",
                      "biomech/kinematics.py")
_INTEGRAND_CODEGEN = {"avoid_stack": True}


def _integrand_source(model, which: str):
    """The C source of the compiled integrand ``which``: "point" (``integrand_function`` with the
    IFT reverse) or "value_grad" (``integrand_value_and_gradient``)."""
    from anklecore.compiled import generate_source

    if which == "point":
        f = integrand_function(model)
        return generate_source(f, _ift_reverse(model, f), _INTEGRAND_CODEGEN)
    return generate_source(integrand_value_and_gradient(model), False, _INTEGRAND_CODEGEN)


def compiled_integrand(model, which: str, cache_dir=None, cached_only: bool = False) -> ca.Function:
    """``casadi.external`` of the integrand ``which`` ("point": (q, w, p) -> c with its exact reverse
    derivative; "value_grad": (q, w, p) -> (c, dc/dq)) from the compiled-code cache, compiled now
    when missing (-O2, minutes with the full model) unless ``cached_only``. Keyed by the model's
    data hash, its smoothing width and the source the functions are built from, so a cache hit
    builds no symbolic expression (building the fused gradient's SX took ~1.3 s of a plan).
    Stand-in models without a data hash are keyed by their built function. Raises
    ``anklecore.compiled.NotCompiledYet`` (cached_only) or ``CompileError`` (no working compiler)."""
    from anklecore.compiled import compile_generated, source_digest

    name = {"point": "path_cost_integrand", "value_grad": "path_cost_value_grad"}[which]
    identity = getattr(model, "data_hash", "") or (
        integrand_function(model) if which == "point" else integrand_value_and_gradient(model)).serialize()
    key = hashlib.sha256("\0".join([name, identity, repr(float(getattr(model, "ligament_smoothing", 0.0))),
                                    source_digest(_INTEGRAND_SOURCES), repr(sorted(_INTEGRAND_CODEGEN.items()))])
                         .encode()).hexdigest()
    lib = compile_generated(name, key, lambda: _integrand_source(model, which), opt="-O2", cache_dir=cache_dir,
                            cached_only=cached_only)
    return ca.external(name, str(lib))


def _compiled_or_none(model, which: str, cache_dir, build_missing: bool):
    """``compiled_integrand``, or None when it is not compiled yet and may not be built now, or when
    no C compiler works here (then a notice, anklecore.compiled.note_fallback)."""
    from anklecore.compiled import CompileError, NotCompiledYet, note_fallback

    try:
        return compiled_integrand(model, which, cache_dir, cached_only=not build_missing)
    except NotCompiledYet:
        return None
    except CompileError as exc:
        note_fallback("path_cost_integrand", exc)
        return None


def path_cost(model, P, w, p, s, f_point=None):
    """(C, quadrature points n x 2, instantaneous cost 1 x n, quadrature weights) of (6.22)."""
    if s.quadrature == "uniform_length":
        pts, dgam = spline.uniform_length_points(P, s.n_quadrature, s.n_sub)
        weights = dgam
    else:
        pts, weights = spline.gauss_points(P, s.gauss_sub, s.gauss_nodes)
    f_point = integrand_function(model) if f_point is None else f_point
    n = pts.shape[0]
    integrand = f_point.map(n)(pts.T, ca.repmat(w, 1, n), ca.repmat(p, 1, n))  # 1 x n
    cost = ca.mtimes(integrand, weights) if s.quadrature == "gauss" else ca.sum2(integrand) * weights
    return cost, pts, integrand, weights


class SplinePathProblem:
    """The key-point NLP, built once for a model and settings; ``solve`` takes start, end, weights
    and the model parameters as NLP parameters."""

    def __init__(self, model, settings: SplineSettings = SplineSettings(), expand: bool = False,
                 compiled: bool = False, cache_dir=None, build_missing: bool = True):
        """``compiled=True`` evaluates the per-pose integrand (and its reverse derivative) through
        generated C code (``compiled_integrand``, cached on disk: the first build compiles for
        minutes with the full model, later ones load the library; ``build_missing=False``: the casadi
        integrand when this model's is not compiled yet). Same cost, same optimum; only with the
        limited-memory Hessian (the second-derivative code of the full model is too large for gcc),
        otherwise the casadi integrand is used."""
        self.model = model
        self.settings = s = settings
        self.names = element_names(model)
        N = s.n_segments
        n_free = int(sum(s.end_free))
        self.n_w = len(self.names)
        self.n_p = len(model.p_nominal)

        z = ca.MX.sym("z", 2 * (N - 1) + n_free)
        start = ca.MX.sym("start", 2)
        end_nom = ca.MX.sym("end", 2)
        w = ca.MX.sym("w", self.n_w)
        p = ca.MX.sym("p", self.n_p)
        P = self._keypoints(z, start, end_nom)
        self.nlp_model = smoothed_model(model, s.ligament_smoothing)
        # compiled: -O2 is ~25 % faster than -O1 here (a one-off ~2 min compile); avoid_stack: ~2e5
        # stack locals otherwise make gcc need many GB; the reverse derivative (through the muscle
        # equilibrium by the IFT) is the exact gradient, all a quasi-Newton Ipopt needs
        f_c = None
        if compiled and s.hessian == "limited-memory":
            f_c = _compiled_or_none(self.nlp_model, "point", cache_dir, build_missing)
        self.compiled = f_c is not None
        self.f_point = f_c if self.compiled else integrand_function(self.nlp_model)
        cost, mid, integrand, dgam = path_cost(model, P, w, p, s, self.f_point)
        # reports use the exact law: the NLP's quadrature, and the thesis's rule whichever
        # quadrature is optimised
        f_exact = integrand_function(model) if self.nlp_model is not model else self.f_point
        cost_exact = path_cost(model, P, w, p, s, f_exact)[0] if self.nlp_model is not model else cost
        cost_u, mid_u, integrand_u, dgam_u = path_cost(model, P, w, p, SplineSettings(
            n_segments=N, quadrature="uniform_length", n_quadrature=s.n_quadrature, n_sub=s.n_sub), f_exact)

        g, self.lbg, self.ubg = [], [], []
        dist2 = [ca.sumsqr(P[N, :] - P[j, :]) for j in range(N + 1)]
        for j in range(2, N):  # (6.24), 1 < j <= N-1
            g.append(dist2[j] - dist2[j - 1])
            self.lbg.append(-ca.inf)
            self.ubg.append(-s.progress_margin_rad2)
        if s.proximity_rad is not None:  # (6.25), 1 <= j <= N
            for j in range(1, N + 1):
                nominal = start.T + (end_nom - start).T * (j / N)
                g.append(ca.sumsqr(P[j, :] - nominal))
                self.lbg.append(-ca.inf)
                self.ubg.append(s.proximity_rad**2)
        if s.min_spacing_fraction:
            nominal2 = ca.sumsqr(end_nom - start) / N**2
            for j in range(1, N + 1):
                g.append(ca.sumsqr(P[j, :] - P[j - 1, :]) - s.min_spacing_fraction**2 * nominal2)
                self.lbg.append(0.0)
                self.ubg.append(ca.inf)
        self.lbg, self.ubg = np.array(self.lbg), np.array(self.ubg)
        g = ca.vertcat(*g) if g else ca.MX.zeros(0, 1)

        par = ca.vertcat(start, end_nom, w, p)
        self.f_cost = ca.Function("spline_cost", [z, par], [cost])  # the NLP's objective
        self.f_cost_exact = ca.Function("spline_cost_exact_law", [z, par], [cost_exact])
        self.f_keypoints = ca.Function("keypoints", [z, par], [P])
        self.f_cost_uniform = ca.Function("spline_cost_uniform_length", [z, par], [cost_u])
        self.f_profile = ca.Function("cost_profile", [z, par], [mid_u, integrand_u, dgam_u])
        # expand=False keeps one compiled SX integrand mapped over the quadrature nodes: expanding
        # copies the whole model statics at every node (minutes to build with the full model)
        # adaptive barrier parameter (probing oracle): over 12 targets across the range all converge,
        # 308 instead of 388 iterations in total, the worst 34 instead of 79, equal or lower costs
        ipopt = {"print_level": 0, "sb": "yes", "tol": s.ipopt_tol, "max_iter": s.max_iter,
                 "mu_strategy": "adaptive", "mu_oracle": "probing"}
        if s.hessian == "limited-memory":
            ipopt["hessian_approximation"] = "limited-memory"
            ipopt["limited_memory_max_history"] = s.lbfgs_history
            # the L-BFGS update as extra rows of one factorised system instead of Sherman-Morrison
            # with 2 x history extra solves: same iterates, ~20 % less time on this 7-variable NLP
            ipopt["limited_memory_aug_solver"] = "extended"
        opts = {"expand": expand, "print_time": False, "ipopt": ipopt}
        self.solver = ca.nlpsol("spline_path", "ipopt", {"x": z, "p": par, "f": cost, "g": g}, opts)

        # Compiled path: Ipopt asks for the gradient at almost every point where it evaluated the
        # cost, and each evaluation is dominated by the muscle equilibrium solves. One call of a
        # per-node (c, dc/dq) function gives cost and exact gradient together, cached per z
        # (same NLP, same iterates to rounding; ~2x fewer solves). ``solve`` uses it; ``solver``
        # (the plain expression NLP) stays for everything else, e.g. its derivatives in p.
        self.f_cost_and_gradient = None
        self._fused_solver = None
        if self.compiled and s.quadrature == "gauss" and _ift_applies(self.nlp_model):
            h = _compiled_or_none(self.nlp_model, "value_grad", cache_dir, build_missing)
            if h is not None:
                # the spline geometry and its derivatives as one small SX function: node positions
                # and quadrature weights both move with the key points
                z_s, start_s, end_s = ca.SX.sym("z", z.numel()), ca.SX.sym("start", 2), ca.SX.sym("end", 2)
                pts_s, weights_s = spline.gauss_points(self._keypoints(z_s, start_s, end_s), s.gauss_sub, s.gauss_nodes)
                geometry = ca.Function("gauss_geometry", [z_s, start_s, end_s], [
                    pts_s.T, weights_s, ca.jacobian(ca.vec(pts_s.T), z_s), ca.jacobian(weights_s, z_s)], {"cse": True})
                pts_T, weights, J_pts, J_weights = geometry(z, start, end_nom)
                n = pts_T.shape[1]
                c_nodes, g_nodes = h.map(n)(pts_T, ca.repmat(w, 1, n), ca.repmat(p, 1, n))  # 1 x n, 2 x n
                C = ca.mtimes(c_nodes, weights)
                grad = ca.mtimes(ca.vec(g_nodes * ca.repmat(weights.T, 2, 1)).T, J_pts) + ca.mtimes(c_nodes, J_weights)
                self.f_cost_and_gradient = ca.Function("spline_cost_and_gradient", [z, par], [C, grad.T],
                                                       ["z", "par"], ["cost", "gradient"])
                self._fused_cost = _CachedCost(self.f_cost_and_gradient, z.numel())
                self._fused_solver = ca.nlpsol("spline_path_fused", "ipopt",
                                               {"x": z, "p": par, "f": self._fused_cost(z), "g": g}, opts)

    # -- layout of the decision vector ----------------------------------------------------------
    def _keypoints(self, z, start, end_nom):
        s = self.settings
        N = s.n_segments
        inner = ca.reshape(z[: 2 * (N - 1)], 2, N - 1).T  # rows p_1..p_{N-1}
        k = 2 * (N - 1)
        end = []
        for i in range(2):
            if s.end_free[i]:
                end.append(z[k])
                k += 1
            else:
                end.append(end_nom[i])
        return ca.vertcat(start.T, inner, ca.horzcat(*end))

    def decision_from_keypoints(self, P: np.ndarray) -> np.ndarray:
        P = np.asarray(P, float)
        free = [P[-1, i] for i in range(2) if self.settings.end_free[i]]
        return np.concatenate([P[1:-1].ravel(), free])

    def parameters(self, start, end, weights, p=None) -> np.ndarray:
        w = weights if isinstance(weights, np.ndarray) else weight_vector(self.model, weights)
        p = self.model.p_nominal if p is None else np.asarray(p, float)
        return np.concatenate([np.asarray(start, float), np.asarray(end, float), w, p])

    def bounds(self, start, end):
        """(lbx, ubx) for (6.23) and the end-point tolerance, in the layout of z."""
        s = self.settings
        lo, hi = np.asarray(self.model.q_lower, float), np.asarray(self.model.q_upper, float)
        lbx = np.tile(lo, s.n_segments - 1)
        ubx = np.tile(hi, s.n_segments - 1)
        for i in range(2):
            if s.end_free[i]:
                lbx = np.append(lbx, max(lo[i], end[i] - s.end_tolerance_rad[i]))
                ubx = np.append(ubx, min(hi[i], end[i] + s.end_tolerance_rad[i]))
        return lbx, ubx

    def check_targets(self, start, end):
        lo, hi = self.model.q_lower, self.model.q_upper
        for label, q in (("start", start), ("target", end)):
            q = np.asarray(q, float).reshape(-1)
            if q.shape != (2,) or not np.all(np.isfinite(q)):
                raise ModelRangeError(f"{label}: expected two finite angles (theta_a, theta_s), got {q.tolist()}")
            for i, name in enumerate(("theta_a", "theta_s")):
                if not lo[i] <= q[i] <= hi[i]:
                    raise ModelRangeError(
                        f"{label}: {name} = {math.degrees(q[i]):.2f} deg is outside the model range "
                        f"[{math.degrees(lo[i]):.1f}, {math.degrees(hi[i]):.1f}] deg")
        if np.linalg.norm(np.asarray(end, float) - np.asarray(start, float)) < 1e-6:
            raise AnkleRehabError("target: equals the start; a point-to-point path needs two different poses")

    # -- evaluation -----------------------------------------------------------------------------
    def cost(self, keypoints, start, end, weights, p=None) -> float:
        par = self.parameters(start, end, weights, p)
        return float(self.f_cost(self.decision_from_keypoints(keypoints), par))

    def profile(self, keypoints, start, end, weights, p=None):
        """(midpoints n x 2, instantaneous cost n, Δγ) along a path."""
        par = self.parameters(start, end, weights, p)
        mid, c, dg = self.f_profile(self.decision_from_keypoints(keypoints), par)
        return np.asarray(mid), np.asarray(c).ravel(), float(dg)

    def solve(self, start=TABLE_6_3_START, end=TABLE_6_3_END, weights=TABLE_6_3_WEIGHTS, p=None,
              initial: np.ndarray | None = None) -> SplineResult:
        start, end = np.asarray(start, float), np.asarray(end, float)
        self.check_targets(start, end)
        wv = weight_vector(self.model, weights)
        par = self.parameters(start, end, wv, p)
        P0 = spline.straight_keypoints(start, end, self.settings.n_segments)
        z0 = self.decision_from_keypoints(P0 if initial is None else initial)
        lbx, ubx = self.bounds(start, end)
        c0 = float(self.f_cost_exact(self.decision_from_keypoints(P0), par))
        t0 = time.perf_counter()
        solver = self.solver
        if self._fused_solver is not None:
            solver = self._fused_solver
            self._fused_cost.set_parameters(par)
        sol = solver(x0=z0, p=par, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t0
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        z = np.asarray(sol["x"]).ravel()
        P = np.asarray(self.f_keypoints(z, par))
        cost_nlp = float(sol["f"])
        cf = float(self.f_cost_exact(z, par)) if self.nlp_model is not self.model else cost_nlp
        ok = bool(st.get("success", False)) and status in SUCCESS_STATUSES and math.isfinite(cf)
        stats = {"solver": "ipopt", "return_status": status, "iterations": int(st.get("iter_count", -1)),
                 "t_wall_total_s": float(st.get("t_wall_total", elapsed)), "success": ok,
                 "n_variables": int(z.size), "n_constraints": int(self.lbg.size),
                 "cost_nlp": cost_nlp, "ligament_smoothing": float(getattr(self.nlp_model, "ligament_smoothing", 0.0))}
        return SplineResult(
            status=status, success=ok, keypoints_initial=P0, keypoints=P, cost_initial=c0, cost_final=cf,
            iterations=int(st.get("iter_count", -1)), solve_time_s=elapsed,
            length_initial_rad=spline.KeypointSpline(P0).length(), length_final_rad=spline.KeypointSpline(P).length(),
            weights={k: float(v) for k, v in zip(self.names, wv) if v > 0}, stats=stats)


class _CachedCost(ca.Callback):
    """z -> cost, for a fixed parameter vector (``set_parameters``), from a (z, par) -> (cost,
    gradient) Function; the value and gradient of the last z are cached, and the Jacobian (the
    gradient, for Ipopt) is served from the cache when Ipopt asks at the same z. The parameters
    are bound, not an input, so derivatives in them are not available from an NLP built on this
    (use the plain expression NLP for those)."""

    def __init__(self, cost_and_gradient: ca.Function, n_z: int):
        ca.Callback.__init__(self)
        self._f = cost_and_gradient
        self.n_z = n_z
        self._par = None
        self._key = None
        self._value = self._gradient = None
        self._jacobian = None  # keep the Jacobian callback alive (casadi holds a weak reference)
        self.construct("spline_cost_cached", {})

    def set_parameters(self, par):
        self._par = ca.DM(np.asarray(par, float).reshape(-1))
        self._key = None

    def evaluate(self, z):
        """(cost, gradient 1 x n_z) at z, as casadi DM (no numpy round trip in Ipopt's loop)."""
        if self._par is None:
            raise AnkleRehabError("internal: the cached spline cost was called before set_parameters")
        z = z if isinstance(z, ca.DM) else ca.DM(np.asarray(z, float).reshape(-1))
        key = z.nonzeros()
        if key != self._key:
            c, g = self._f.call([z, self._par])
            self._value, self._gradient, self._key = c, g.T, key
        return self._value, self._gradient

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_z, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        return [self.evaluate(arg[0])[0]]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _CachedGradient(self, name, opts)
        return self._jacobian


class _CachedGradient(ca.Callback):
    """The Jacobian (1 x n_z) of a _CachedCost, from its cache."""

    def __init__(self, cost: _CachedCost, name: str, opts: dict):
        ca.Callback.__init__(self)
        self._cost = cost
        self.construct(name, opts)

    def get_n_in(self):
        return 2  # z and the nominal output

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._cost.n_z, 1) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self._cost.n_z)

    def eval(self, arg):
        return [self._cost.evaluate(arg[0])[1]]


# --- from a path to a timed trajectory -------------------------------------------------------------
DEFAULT_PEAK_SPEED_RAD_S = math.radians(20.0)  # [ASSUMPTION] a slow passive exercise


def min_jerk_duration(length_rad: float, peak_speed_rad_s: float = DEFAULT_PEAK_SPEED_RAD_S) -> float:
    """Duration of a minimum-jerk move whose peak path speed (1.875 L/T) equals peak_speed."""
    return 1.875 * length_rad / peak_speed_rad_s


def timed_path(keypoints, duration_s: float, period_s: float, n_grid: int = 20001):
    """Samples (t, q, q̇, t at each key point) of the key-point path traversed with a
    minimum-jerk time law in path length, rest to rest, every ``period_s`` seconds (the duration is
    rounded up to whole periods)."""
    if not duration_s > 0:
        raise AnkleRehabError(f"duration = {duration_s!r} s: must be positive")
    sp = spline.KeypointSpline(keypoints)
    # dense λ grid containing the breakpoints, so γ(λ) is integrated segment by segment
    lam_grid = np.unique(np.concatenate([np.linspace(0, 1, n_grid), sp.lam]))
    speed = np.linalg.norm(sp.derivative(lam_grid), axis=1)
    # the trapezoidal rule, cumulated (scipy.integrate's import would cost ~0.4 s of the command)
    gam = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(lam_grid))])
    n = max(int(math.ceil(duration_s / period_s - 1e-9)), 1)
    T = n * period_s
    t = np.arange(n + 1) * period_s
    tau = t / T
    g = gam[-1] * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    gd = gam[-1] * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    lam = np.interp(g, gam, lam_grid)
    q = sp.evaluate(lam)
    d = sp.derivative(lam)
    qd = d / np.linalg.norm(d, axis=1, keepdims=True) * gd[:, None]
    # times at which the key points are passed: invert the time law at their path lengths
    g_key = np.interp(sp.lam, lam_grid, gam)
    tf = np.linspace(0, 1, 4001)
    t_key = np.interp(g_key, gam[-1] * (10 * tf**3 - 15 * tf**4 + 6 * tf**5), tf * T)
    t_key[0], t_key[-1] = 0.0, T
    return t, q, qd, t_key
