"""The collocation NLP of optimize.collocation as generated C code, cached on disk: a planner a
therapist does not wait for.

The same problem as ``CollocationProblem`` (the same variables, constraints, bounds, cost, exact
Hessian and Ipopt options; the same exact-law re-evaluation of the result), built once into two
shared libraries in the compiled-code cache (``anklecore.compiled``):

- the *node library*: the per-node functions of ``collocation.node_function_set`` (the model's
  dynamics, cost integrand, tensions and actuator lengths as scaled lifted outputs, their SX
  Jacobian and Hessian, the initial-guess forces, the exact model's check). Keyed by the model's
  data hash, the platform's kinematics, the settings that enter the node functions and the source
  of the code that builds them; the slow one-off (~6.5 min of gcc at -O2), shared by every exercise.
- the *NLP library* of one exercise structure (waypoint count and timing, cyclic, hold, scheme,
  N): Ipopt's nlp_f/g, grad_f, jac_g and hess_l, the parametric constraint bounds and the layout
  of the variables and parameters, generated from the ``CollocationProblem`` built on the node
  library's functions and linked against it.

A cache hit needs neither the symbolic build (seconds: SX expressions of the model, MX graphs of the
NLP, their derivatives) nor code generation: the key is hashed from what determines the code. The
solve then runs Ipopt on compiled code (milliseconds per iteration instead of the SX virtual
machine's tenths of seconds). Without a working C compiler ``compiled_problem`` returns the plain
``CollocationProblem`` (same results, slower).
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Mapping

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError
from anklecore.compiled import source_digest
from optimize import collocation as C
from optimize.spline_problem import SUCCESS_STATUSES, element_names

log = logging.getLogger(__name__)

#: the node library's functions (collocation.node_function_set's names -> C symbol names)
NODE_SYMBOLS = {"node": "node", "moment": "robot_moment", "forces_for": "forces_for", "lift": "node_scaled",
                "lift_jac": "jac_node_scaled", "lift_hes": "hes_node_scaled", "check": "check"}
# avoid_stack: the Hessian's ~10^5 locals on the stack make gcc take far longer and gigabytes
NODE_CODEGEN = {"avoid_stack": True, "with_jac_sparsity": True}
# nlpsol loads nlp_f, nlp_g, nlp_grad_f, nlp_jac_g and nlp_hess_l from the library by these names: f and g
# apart, so that an evaluation of f does not evaluate the model at every node too
NLP_SYMBOLS = ("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_bounds", "nlp_layout")
VARIABLES = ("Xs", "Us", "Ys", "Xms", "Ums", "Yms")
# the code the node library's content follows from (any change compiles anew): the functions that
# build the node functions, and the model's and platform's modules
_NODE_CODE = ("node_function_set", "_node_functions", "_scales", "_platform_functions")
_SOURCES = ("optimize/spline_problem.py", "biomech/model.py", "biomech/ligament.py", "biomech/muscle.py",
            "biomech/kinematics.py", "robot_interface/platform.py")
#: the NLP library evaluates its per-node functions (model, Jacobian, Hessian: ~3/4 of a solve at
#: N = 100) with OpenMP threads (the threads: $OMP_NUM_THREADS, default every core); same results
NLP_MAP, NLP_FLAGS = ("openmp", 2), ("-fopenmp",)
#: a warm start not converged after this many Ipopt iterations gives way to the next start (a cold
#: solve of the bench's exercises takes 12-16; the unmoved start of a hold back to its first target
#: wandered to the 300-iteration limit)
WARM_MAX_ITER = 60


def _source_hash() -> str:
    import inspect

    h = hashlib.sha256()
    for name in _NODE_CODE:
        h.update(inspect.getsource(getattr(C, name)).encode())
    h.update(source_digest(_SOURCES).encode())
    return h.hexdigest()


def _model_identity(model) -> str:
    """The model's data hash (biomech.model.AnkleModel); for a stand-in model without one (tests'
    small models), the hash of its serialized Functions that the NLP uses."""
    h = getattr(model, "data_hash", "")
    if h:
        return str(h)
    parts = [repr(tuple(model.ligament_names)), repr(tuple(getattr(model, "muscle_names", ()))),
             np.asarray(model.p_nominal, float).tobytes().hex(), repr(getattr(model, "ligament_smoothing", 0.0))]
    for name in ("f_rhs_passive", "f_static", "f_foot_rotation"):
        parts.append(getattr(model, name).serialize())
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


def node_key(model, platform, settings: C.CollocationSettings) -> str:
    """What the node library's code follows from: the model's data, the platform's kinematics (its
    serialized symbolic function), the node settings and the source."""
    f_plat, lmin, lmax = C._platform_functions(platform)
    s = settings
    return hashlib.sha256("\0".join([
        _source_hash(), _model_identity(model), f_plat.serialize(), repr(NODE_SYMBOLS), repr(NODE_CODEGEN),
        repr((s.ligament_states, float(s.force_scale_N), float(s.ligament_smoothing)))]).encode()).hexdigest()


@contextlib.contextmanager
def _without_casadi_openmp_warning():
    """casadi's Python build has no OpenMP, and every openmp map it constructs warns that its own
    evaluation falls back to serial; the generated C code is parallel, so that warning would only
    mislead. Everything else written to stderr meanwhile is passed on."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            rest = [ln for ln in tmp.read().decode(errors="replace").splitlines(keepends=True)
                    if "WITH_OPENMP" not in ln]
            if rest:
                sys.stderr.write("".join(rest))


def nlp_key(model, platform, exercise: C.Exercise, settings: C.CollocationSettings) -> str:
    """``node_key`` + the exercise structure, the platform's stroke and all settings (the NLP's code)."""
    _, lmin, lmax = C._platform_functions(platform)
    structure = (len(exercise.waypoints), tuple(w[0] for w in exercise.waypoints), exercise.cyclic,
                 exercise.hold_fraction)
    code = source_digest(("optimize/collocation_compiled.py", "optimize/collocation.py"))
    return hashlib.sha256("\0".join([node_key(model, platform, settings), code, repr(structure), repr(settings),
                                     np.asarray(lmin, float).tobytes().hex(), np.asarray(lmax, float).tobytes().hex()])
                          .encode()).hexdigest()


def _generate(functions, with_jac_sparsity: bool = False, **codegen) -> str:
    """C source of ``functions``; ``with_jac_sparsity``: with their Jacobian sparsity patterns too
    (what casadi's sparsity propagation through an external needs when the NLP is built on it)."""
    cg = ca.CodeGenerator("collocation.c", {"with_header": False, **codegen})
    for f in functions:
        cg.add(f, with_jac_sparsity)
    return cg.dump()


def node_library(model, platform, settings: C.CollocationSettings, cache_dir=None, cached_only: bool = False) -> dict:
    """The node functions as ``casadi.external``s of the cached node library (compiled on a miss,
    unless ``cached_only``: then anklecore.compiled.NotCompiledYet)."""
    from anklecore.compiled import compile_generated

    def generate():
        fun = C.node_function_set(model, platform, settings)
        return _generate([fun[k] for k in NODE_SYMBOLS], **NODE_CODEGEN)

    # -O2: the node functions are ~3/4 of a solve's function time; at -O2 an N = 100 cold solve takes
    # 0.71 s instead of 1.03 s, for a one-off compile of ~6.5 min and ~3 GB (-O1: ~4.5 min)
    lib = compile_generated("collocation_nodes", node_key(model, platform, settings), generate, opt="-O2",
                            cache_dir=cache_dir, cached_only=cached_only)
    return {k: ca.external(sym, str(lib)) for k, sym in NODE_SYMBOLS.items()} | {"_library": lib}


def _layout(problem: C.CollocationProblem) -> ca.Function:
    """() -> the index of each variable block in x and of each parameter in p (column-major), as a
    Function with no inputs (generated into the NLP library beside the NLP)."""
    o = problem.opti
    ar_x, ar_p = np.arange(o.nx, dtype=float), np.arange(o.np, dtype=float)
    of_x = lambda e: ca.Function("ix", [o.x], [ca.vec(e)])(ar_x)  # noqa: E731  (the blocks are selections of x)
    of_p = lambda e: ca.Function("ip", [o.p], [ca.vec(e)])(ar_p)  # noqa: E731
    names, outs = [], []
    for name in VARIABLES:
        if hasattr(problem, name):
            names.append("x_" + name)
            outs.append(of_x(getattr(problem, name)))
    if problem.settings.free_time:
        names.append("x_T")
        outs.append(of_x(problem.T))
    params = dict(problem.par, T=None if problem.settings.free_time else problem.T)
    for name, sym in params.items():
        if sym is not None:
            names.append("p_" + name)
            outs.append(of_p(sym))
    return ca.Function("nlp_layout", [], outs, [], names)


def nlp_library(model, platform, exercise, settings, nodes, cache_dir=None) -> Path:
    """The cached NLP library of one exercise structure (compiled on a miss, linked against the
    node library)."""
    from anklecore.compiled import compile_generated

    def generate():
        with _without_casadi_openmp_warning():
            pr = C.CollocationProblem(model, platform, exercise, settings, nodes=nodes, map_parallelization=NLP_MAP)
        o = pr.opti
        nlp = ca.Function("nlp", [o.x, o.p], [o.f, o.g], ["x", "p"], ["f", "g"])
        f_only = ca.Function("nlp_f", [o.x, o.p], [o.f], ["x", "p"], ["f"])
        g_only = ca.Function("nlp_g", [o.x, o.p], [o.g], ["x", "p"], ["g"])
        grad_f = ca.Function("nlp_grad_f", [o.x, o.p], [o.f, ca.gradient(o.f, o.x)], ["x", "p"], ["f", "grad_f_x"])
        bounds = ca.Function("nlp_bounds", [o.p], [o.lbg, o.ubg], ["p"], ["lbg", "ubg"])
        return _generate([nlp, f_only, g_only, grad_f, pr._jac_g, pr._hess_lag, bounds, _layout(pr)])

    lib = compile_generated("collocation_nlp", nlp_key(model, platform, exercise, settings), generate, opt="-O2",
                            link=[nodes["_library"]], cache_dir=cache_dir, extra_flags=NLP_FLAGS)
    _keep_loaded(lib)
    return lib


_RESIDENT: set = set()


def _keep_loaded(lib: Path) -> None:
    """Load the NLP library once more, with RTLD_NODELETE, so that it stays in the process: its
    OpenMP worker threads (libgomp, loaded with it) outlive the casadi objects that use it, and
    casadi unloading it under them when the last of those was freed crashed the process
    (segmentation fault; tests/test_collocation_compiled.py)."""
    import ctypes

    if str(lib) not in _RESIDENT:
        ctypes.CDLL(str(lib), mode=os.RTLD_NOW | getattr(os, "RTLD_NODELETE", 0))
        _RESIDENT.add(str(lib))


class _Progress(ca.Callback):
    """Ipopt's iteration callback: ``report(iteration, objective, constraint violation)``."""

    def __init__(self, report: Callable[[int, float, float], None], nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self._report, self._n, self.iteration = report, (nx, 1, ng, nx, ng, np_), 0
        self.lbg = self.ubg = None
        self.construct("collocation_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._n[i], 1)

    def eval(self, arg):
        g = np.asarray(arg[2]).ravel()
        viol = float(np.max(np.r_[0.0, self.lbg - g, g - self.ubg])) if g.size else 0.0
        self._report(self.iteration, float(arg[1]), viol)
        self.iteration += 1
        return [0]


class CompiledCollocationProblem(C.CollocationProblem):
    """``CollocationProblem``'s NLP from the compiled libraries (see the module docstring): the same
    constructor arguments and ``solve``; ``progress``: called as ``progress(iteration, objective,
    constraint violation)`` at every Ipopt iteration (None: quiet). No ``sensitivity`` (the
    compiled functions carry no further derivatives; use ``CollocationProblem``)."""

    compiled = True

    def __init__(self, model, platform, exercise: C.Exercise, settings: C.CollocationSettings = C.CollocationSettings(),
                 *, cache_dir=None, progress: Callable[[int, float, float], None] | None = None,
                 build_missing: bool = True):
        s = settings
        # the NLP's smoothed model lives in the compiled code: the exact one serves for names, ranges and
        # p (building the smoothed variant's Functions would take longer than the solve)
        self.model_exact = self.model = model
        width = float(s.ligament_smoothing)
        smoothed = width and hasattr(model, "with_ligament_smoothing") and width != model.ligament_smoothing
        self._nlp_smoothing = width if smoothed else 0.0
        self.platform, self.exercise, self.settings, self.progress = platform, exercise, settings, progress
        C.Exercise.__post_init__(exercise)
        N = s.n_intervals
        self.wp_nodes = [int(round(f * N)) for f, _ in exercise.waypoints]
        if len(set(self.wp_nodes)) != len(self.wp_nodes):
            raise AnkleRehabError(f"exercise: {len(exercise.waypoints)} waypoints need more than {N} intervals")
        if exercise.hold_fraction > 0 and not 0 < int(round((1 - exercise.hold_fraction) * N)) < N:
            raise AnkleRehabError(f"exercise: hold_fraction = {exercise.hold_fraction} leaves no move or no hold "
                                  f"interval with {N} intervals")
        self.names = element_names(model)
        n_lig = len(model.ligament_names)
        n_d = n_lig if s.ligament_states else 0
        self._nodes = node_library(model, platform, s, cache_dir, cached_only=not build_missing)
        self.f_node, self.f_moment, self.f_forces_for = (self._nodes[k] for k in ("node", "moment", "forces_for"))
        self.f_dyn = C._dyn_from_node(self.f_node)
        self.n_F = int(self.f_forces_for.size1_out(0))
        self.nx, self.n_lig, self.n_delta = 4 + n_d, n_lig, n_d
        self._sx, self._sy = C._scales(n_d, n_lig, self.n_F, float(s.force_scale_N))
        self.actuator_speed_max_default = float(platform.geometry.speed_max)
        lib = self._library = str(nlp_library(model, platform, exercise, s, self._nodes, cache_dir))
        self._nlp = {k: ca.external(k, lib) for k in NLP_SYMBOLS}
        layout = self._nlp["nlp_layout"]
        self._idx = {layout.name_out(i): np.asarray(v, int).ravel() for i, v in enumerate(layout.call([]))}
        self._nz, self._np = int(self._nlp["nlp"].nnz_in(0)), int(self._nlp["nlp"].nnz_in(1))
        self._ng = int(self._nlp["nlp"].nnz_out(1))
        self._lift_list = [(self._nodes["lift"], "Ys", N + 1, 2)] + \
            ([(self._nodes["lift"], "Yms", N, 2)] if s.scheme == "hermite-simpson" else [])
        self._solvers: dict = {}
        self._last = None

    # -- the solver ------------------------------------------------------------------------------
    def _solver(self, tol: float, warm: bool, with_progress: bool):
        key = (tol, warm, with_progress)
        if key not in self._solvers:
            # calc_lam_p: the multipliers of the bounds and parameters would need derivatives the libraries do not carry
            ipopt = C.ipopt_options(self.settings, tol, warm)
            if warm:  # a warm start that has not converged by then is replaced (see solve)
                ipopt["max_iter"] = min(int(ipopt["max_iter"]), WARM_MAX_ITER)
            opts = {"print_time": False, "calc_lam_p": False, "calc_lam_x": False, "no_nlp_grad": True,
                    "ipopt": ipopt}
            cb = None
            if with_progress:
                cb = _Progress(self._report, self._nz, self._ng, self._np)
                opts["iteration_callback"] = cb
            # from the library: nlpsol takes nlp_f, nlp_g, nlp_grad_f, nlp_jac_g, nlp_hess_l from it by name
            self._solvers[key] = (ca.nlpsol("collocation", "ipopt", self._library, opts), cb)
        return self._solvers[key]

    def _report(self, iteration, objective, violation):
        if self.progress is not None:
            self.progress(iteration, objective, violation)

    def _vector(self, values: list, prefix: str, n: int) -> np.ndarray:
        out = np.zeros(n)
        for name, v in values:
            out[self._idx[prefix + name]] = np.ravel(np.asarray(v, float), order="F")
        return out

    def _block(self, z, name, rows):
        return z[self._idx["x_" + name]].reshape(rows, -1, order="F")

    #: a warm re-solve that fails from the previous solution tries it moved to the new waypoints
    #: (False: straight to the cold start)
    move_warm_start = True

    def warm_start_point(self, exercise: C.Exercise, p, wv) -> np.ndarray:
        """The second start of a warm re-solve for ``exercise`` (the first is the previous solution
        as it is): the previous solution moved to the new waypoints. Its q, q̇, q̈ change by the
        difference of the two exercises' minimum-jerk guesses (exact at the waypoints), the forces
        by what that change of motion needs (``forces_for``), the ligament states stay, and the
        lifted outputs are re-evaluated so that the lifting rows hold. Measured on the default model, N = 100, new target / back /
        new target (``python -m bench optimize``'s exercises), Ipopt iterations moved against the
        previous solution as it is: point to point 7/6/7 against 5/6/5, cycle 4/6/4 against 6/6/6,
        hold 6/5/6 against 6/300/6 (the unmoved start back to the first target ran into the
        iteration limit); the same optima. Faster as a rule from the unmoved start, more robust
        moved: hence first the one, then the other. The previous solution itself (no second warm
        start) for Hermite-Simpson, a free duration, or ``move_warm_start = False``."""
        z, _, _, previous = self._last
        s = self.settings
        if not self.move_warm_start or s.scheme != "trapezoidal" or s.free_time:
            return z
        N = s.n_intervals
        sx, sy, fs = self._sx[:, None], self._sy[:, None], s.force_scale_N
        X, U = self._block(z, "Xs", self.nx) * sx, self._block(z, "Us", self.n_F) * fs
        qdd = (self._block(z, "Ys", len(self._sy)) * sy)[2:4]  # the lifted ẋ's accelerations
        T0, T1 = float(previous.duration_s), float(exercise.duration_s)
        q0, qd0, qdd0 = C._min_jerk(previous, N, T0)
        q1, qd1, qdd1 = C._min_jerk(exercise, N, T1)
        # in the normalised time τ = t / T the guesses differ by (q1 - q0)(τ); rates follow from T
        X_new = X.copy()
        X_new[0:2] = X[0:2] + (q1 - q0).T
        X_new[2:4] = (X[2:4] * T0 + (qd1 * T1 - qd0 * T0).T) / T1
        qdd_new = (qdd * T0**2 + (qdd1 * T1**2 - qdd0 * T0**2).T) / T1**2
        pv = self.model.p_nominal if p is None else np.asarray(p, float)
        P = np.repeat(pv[:, None], N + 1, axis=1)
        forces = self.f_forces_for.map(N + 1)
        U_new = U + np.asarray(forces(X_new, qdd_new, P)) - np.asarray(forces(X, qdd, P))
        V = np.vstack([X_new / sx, U_new / fs])
        lift = self._nodes["lift"].map(N + 1)
        moved = z.copy()
        for name, value in (("Xs", X_new / sx), ("Us", U_new / fs),
                            ("Ys", np.asarray(lift(V, P, np.repeat(np.asarray(wv, float)[:, None], N + 1, 1))))):
            moved[self._idx["x_" + name]] = np.ravel(value, order="F")
        return moved

    def guess_cost(self, exercise: C.Exercise | None = None, p=None) -> float:
        raise AnkleRehabError("CompiledCollocationProblem: the guess cost comes with each result (cost_initial)")

    def sensitivity(self, *args, **kwargs):
        raise AnkleRehabError("sensitivity needs the symbolic CollocationProblem (collocation.CollocationProblem)")

    def solve(self, exercise: C.Exercise | None = None, limits: C.Limits = C.Limits(),
              weights: Mapping[str, float] | None = None, p=None, warm_start: bool = True) -> C.CollocationResult:
        ex, weights = self._check_solve_arguments(exercise, weights, limits)
        pvec = self._vector(self._parameter_values(ex, limits, weights, p, ex.duration_s), "p_", self._np)
        lbg, ubg = (np.asarray(v, float).ravel() for v in self._nlp["nlp_bounds"](pvec))
        wv = pvec[self._idx["p_W"]]
        z_guess = self._vector(self._guess_by_name(ex, p, wv, self._lift_list), "x_", self._nz)
        # the starts tried in turn until one converges: the previous solution, then (if that warm start
        # does not converge within WARM_MAX_ITER iterations) the previous solution moved to the new
        # waypoints, then the cold start; times and iterations are the sum over the attempts
        starts = ["previous", "moved", "cold"] if warm_start and self._last is not None else ["cold"]
        elapsed, t_wall, iterations = 0.0, 0.0, 0
        for start in starts:
            warm = start != "cold"
            if start == "previous":
                x0 = self._last[0]
            elif start == "moved":  # built only when the previous solution did not converge
                x0 = self.warm_start_point(ex, p, wv)
                if x0 is self._last[0]:  # not moved (see warm_start_point): already tried
                    continue
            else:
                x0 = z_guess
            solver, cb = self._solver(self.settings.ipopt_tol, warm, self.progress is not None)
            args = dict(x0=x0, p=pvec, lbg=lbg, ubg=ubg)
            if warm:
                args.update(lam_g0=self._last[1], lam_x0=self._last[2])
            if cb is not None:
                cb.iteration, cb.lbg, cb.ubg = 0, lbg, ubg
            t0 = time.perf_counter()
            out = solver(**args)
            elapsed += time.perf_counter() - t0
            st = solver.stats()
            t_wall += float(st.get("t_wall_total", 0.0))
            iterations += int(st.get("iter_count", 0))
            status = str(st.get("return_status", "unknown"))
            ok = bool(st.get("success", False)) and status in SUCCESS_STATUSES
            if ok:
                break
            log.debug("collocation: the %s start did not converge (%s)", start, status)
        self.last_start = start
        z = np.asarray(out["x"], float).ravel()
        if ok:
            self._last = (z, np.asarray(out["lam_g"]).ravel(), np.asarray(out["lam_x"]).ravel(), ex)
        sx, fs = self._sx[:, None], self.settings.force_scale_N
        X, U = (self._block(z, "Xs", self.nx) * sx).T, (self._block(z, "Us", self.n_F) * fs).T
        Xm = Um = None
        if self.settings.scheme == "hermite-simpson":
            Xm, Um = (self._block(z, "Xms", self.nx) * sx).T, (self._block(z, "Ums", self.n_F) * fs).T
        T = float(z[self._idx["x_T"]][0]) if self.settings.free_time else float(ex.duration_s)
        cost_initial = float(self._nlp["nlp_f"](z_guess, pvec))
        pv = self.model.p_nominal if p is None else np.asarray(p, float)
        return self._result(status, ok, iterations, elapsed, t_wall or elapsed,
                            warm, limits, X, U, T, Xm, Um, float(out["f"]), cost_initial, pv, wv)


def compiled_problem(model, platform, exercise: C.Exercise, settings: C.CollocationSettings = C.CollocationSettings(),
                     *, cache_dir=None, progress=None, build_missing: bool = True) -> C.CollocationProblem:
    """A ``CompiledCollocationProblem``, or the symbolic ``CollocationProblem`` when no C compiler
    works here (a notice is logged once, anklecore.compiled.note_fallback), or, with
    ``build_missing=False``, when this model's node library is not compiled yet (compiling it takes
    minutes: a new personal model should not make a therapist wait for gcc; same NLP, slower solve)."""
    from anklecore.compiled import CompileError, NotCompiledYet, note_fallback

    try:
        return CompiledCollocationProblem(model, platform, exercise, settings, cache_dir=cache_dir, progress=progress,
                                          build_missing=build_missing)
    except NotCompiledYet:
        log.info("the compiled planner for this model is not built yet: solving the same NLP symbolically "
                 "('anklerehab plan --compile ...' builds it once, about 7 minutes)")
        pr = C.CollocationProblem(model, platform, exercise, settings)
        pr.progress = progress
        return pr
    except CompileError as exc:
        note_fallback("collocation NLP", exc)
        pr = C.CollocationProblem(model, platform, exercise, settings)
        pr.progress = progress
        return pr


__all__ = ["CompiledCollocationProblem", "compiled_problem", "nlp_key", "node_key"]
