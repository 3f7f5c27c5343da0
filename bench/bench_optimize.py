"""Benchmarks of optimize/: the Table 6.3 problem (ours: Ipopt with exact CasADi gradients through
the compiled integrand, cost and gradient fused per point, vs scipy SLSQP with finite-difference
gradients on the plain casadi cost, the approach of the thesis's fmincon; identical NLP objective,
start and constraints; the costs printed are the exact ligament law's), and collocation N = 100,
cold solve and warm re-solve for a new target, today's symbolic NLP beside the compiled one, for a
point-to-point move, a cycle and a hold, and the plan command end to end. Times are best of 3."""
from __future__ import annotations

import math
import time

import numpy as np


def _best(fn, n=3):
    out = [fn() for _ in range(n)]
    return min(out, key=lambda r: r[0])


def bench_table63(model, repeats=3):
    from scipy.optimize import minimize

    from anklecore.compiled import cache_directory
    from optimize import spline_problem as SP

    # ours: compiled integrand from the on-disk cache; the first build of a process may compile
    before = set(cache_directory().glob("path_cost_integrand_*.so"))
    t0 = time.perf_counter()
    SP.SplinePathProblem(model, compiled=True)
    first_build = time.perf_counter() - t0
    compiled_now = set(cache_directory().glob("path_cost_integrand_*.so")) != before

    def cold():
        t = time.perf_counter()
        pr = SP.SplinePathProblem(model, compiled=True)  # fresh object, library from the cache
        build = time.perf_counter() - t
        r = pr.solve()
        return r.solve_time_s, r, build, pr

    t_cold, res, build, pr = _best(cold, repeats)
    t_warm, res_w = _best(lambda: (lambda r: (r.solve_time_s, r))(pr.solve()), repeats)

    # baseline: SLSQP + finite differences on the plain (VM) casadi cost, identical start
    plain = SP.SplinePathProblem(model)
    par = plain.parameters(SP.TABLE_6_3_START, SP.TABLE_6_3_END, SP.TABLE_6_3_WEIGHTS)
    lbx, ubx = plain.bounds(SP.TABLE_6_3_START, SP.TABLE_6_3_END)
    nlp_g = plain.solver.get_function("nlp_g")
    gf = lambda x: np.asarray(nlp_g(x, par)).ravel()  # noqa: E731  identical constraints
    # only the finite sides (an infinite bound would give inf - inf = nan in SLSQP's differences)
    up, lo = np.isfinite(plain.ubg), np.isfinite(plain.lbg)
    cons = [{"type": "ineq", "fun": lambda x: (plain.ubg - gf(x))[up]},
            {"type": "ineq", "fun": lambda x: (gf(x) - plain.lbg)[lo]}]
    z0 = plain.decision_from_keypoints(res.keypoints_initial)

    def slsqp(problem):
        """SLSQP with finite differences on ``problem``'s NLP objective (identical cost)."""
        def run():
            t = time.perf_counter()
            sl = minimize(lambda x: float(problem.f_cost(x, par)), z0, method="SLSQP", bounds=list(zip(lbx, ubx)),
                          constraints=cons, options={"maxiter": 300, "ftol": 1e-9})
            return time.perf_counter() - t, sl
        return _best(run, repeats)

    t_slsqp, sl = slsqp(plain)
    # the same SLSQP on our compiled cost: separates what compilation gives from what exact
    # derivatives and Ipopt give
    t_slsqp_c, sl_c = slsqp(pr)
    return {"first_build_s": first_build, "compiled_now": compiled_now, "compiled": pr.compiled, "build_s": build,
            "cold_s": t_cold, "warm_s": t_warm, "ours_iter": res.iterations, "warm_iter": res_w.iterations,
            "ours_cost": res.cost_final, "warm_cost": res_w.cost_final, "ours_status": res.status, "C0": res.cost_initial,
            "slsqp_s": t_slsqp, "slsqp_iter": int(sl.nit), "slsqp_cost": float(plain.f_cost_exact(sl.x, par)),
            "slsqp_success": bool(sl.success), "slsqp_compiled_s": t_slsqp_c, "slsqp_compiled_iter": int(sl_c.nit),
            "slsqp_compiled_cost": float(plain.f_cost_exact(sl_c.x, par)), "end_deg": np.degrees(res.end_rad).tolist()}


EXERCISES_N100 = ("point_to_point", "cycle", "hold")


def _exercise(kind):
    from optimize import collocation as C

    if kind == "point_to_point":
        return C.point_to_point((0.0, 0.0), (math.radians(20), math.radians(10)), 3.0)
    if kind == "cycle":
        return C.cycle_from_rest("dorsi_plantar", (math.radians(15), 0.0), 4.0)
    return C.hold_at_end_range((0.0, 0.0), (math.radians(20), math.radians(10)), 2.0, 1.0)


def _new_target(kind, ex):
    pts = ex.points.copy()
    if kind == "cycle":
        return ex.with_points(pts * 0.8)  # a smaller amplitude
    pts[-1] = (math.radians(15), math.radians(5))
    return ex.with_points(pts)


def bench_collocation(model, N=100, kind="point_to_point", compiled=False):
    """build (a new problem object; for the compiled one its libraries from the cache), cold solve,
    warm re-solve for a new target, of today's symbolic CollocationProblem or the compiled one."""
    from optimize import collocation as C
    from optimize import collocation_compiled as CC
    from robot_interface.platform import default_platform

    plat = default_platform()
    ex = _exercise(kind)
    settings = C.CollocationSettings(n_intervals=N)
    if compiled:
        CC.CompiledCollocationProblem(model, plat, ex, settings)  # compiles once if not cached
    t0 = time.perf_counter()
    pr = (CC.CompiledCollocationProblem if compiled else C.CollocationProblem)(model, plat, ex, settings)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    cold = pr.solve(ex)
    cold_total = time.perf_counter() - t0  # + guess, result assembly and the exact-law re-evaluation
    t0 = time.perf_counter()
    warm = pr.solve(_new_target(kind, ex))
    warm_total = time.perf_counter() - t0
    return {"build_s": build, "cold_s": cold.solve_time_s, "cold_total_s": cold_total, "cold_iter": cold.iterations,
            "cold_status": cold.status, "cold_cost": cold.cost, "warm_s": warm.solve_time_s, "warm_total_s": warm_total,
            "warm_iter": warm.iterations, "warm_status": warm.status, "warm_cost": warm.cost, "q": cold.q,
            # the optimum re-evaluated with the exact ligament law (the NLP uses the smooth one)
            "cold_exact_law": cold.stats.get("exact_law"), "warm_exact_law": warm.stats.get("exact_law")}


def _end_to_end(args, repeats=3):
    """Best wall time of the plan command in a new process (caches on disk warm: one run first)."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "anklerehab.cli", "--quiet", "plan", *args, "--out", str(Path(d) / "p.json")]
        subprocess.run(cmd, check=True, capture_output=True, timeout=900)
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, timeout=900)
            out.append(time.perf_counter() - t0)
    return min(out)


def main() -> None:
    from biomech.model import build_default_model

    model = build_default_model()
    r = bench_table63(model)
    print("Table 6.3 key-point problem (full default model), best of 3", flush=True)
    print(f"  compiled integrand: {r['compiled']}; first build in this process {r['first_build_s']:.2f} s "
          f"({'compiled the library now: one-off' if r['compiled_now'] else 'library from the cache, no compile'})")
    print(f"  ours  cold (fresh problem, cached library): {r['cold_s']:.3f} s, {r['ours_iter']} it, "
          f"C0 = {r['C0']:.5g}, Cf = {r['ours_cost']:.6g} ({r['ours_status']}); problem build {r['build_s']:.2f} s")
    print(f"  ours  warm re-solve (same object)         : {r['warm_s']:.3f} s, {r['warm_iter']} it, Cf = {r['warm_cost']:.6g}")
    print(f"  SLSQP (finite differences, plain casadi)  : {r['slsqp_s']:.3f} s, {r['slsqp_iter']} it, "
          f"Cf = {r['slsqp_cost']:.6g} (success {r['slsqp_success']})")
    print(f"  SLSQP (finite differences, our compiled cost): {r['slsqp_compiled_s']:.3f} s, {r['slsqp_compiled_iter']} it, "
          f"Cf = {r['slsqp_compiled_cost']:.6g}")
    print(f"  (Cf_ours - Cf_slsqp) / Cf_slsqp = {(r['ours_cost'] - r['slsqp_cost']) / r['slsqp_cost']:+.1e} "
          f"(both local optima of the same NLP)")
    print(f"  speed-up SLSQP/ours: cold {r['slsqp_s'] / r['cold_s']:.1f}x, warm {r['slsqp_s'] / r['warm_s']:.1f}x   "
          f"(target: cold < 0.5 s, >= 20x)")
    print(f"  of which exact derivatives + Ipopt alone (both on the compiled cost): "
          f"{r['slsqp_compiled_s'] / r['cold_s']:.1f}x", flush=True)
    print("Collocation N = 100, trapezoidal, full model: today's symbolic CollocationProblem (baseline) vs the "
          "compiled NLP (optimize.collocation_compiled); solve times are Ipopt's, 'total' adds guess and exact-law check")
    for kind in EXERCISES_N100:
        b = bench_collocation(model, kind=kind)
        c = bench_collocation(model, kind=kind, compiled=True)
        dq = float(np.max(np.abs(b["q"] - c["q"])))
        print(f"  {kind}:")
        for label, r in (("baseline", b), ("compiled", c)):
            print(f"    {label:9s} build {r['build_s']:6.2f} s; cold {r['cold_s']:6.3f} s (total {r['cold_total_s']:.3f} s, "
                  f"{r['cold_iter']} it, {r['cold_status']}, cost {r['cold_cost']:.6g}); warm new target {r['warm_s']:6.3f} s "
                  f"(total {r['warm_total_s']:.3f} s, {r['warm_iter']} it, cost {r['warm_cost']:.6g})", flush=True)
        print(f"    speed-up baseline/compiled: build {b['build_s'] / c['build_s']:.0f}x, cold {b['cold_s'] / c['cold_s']:.1f}x, "
              f"warm {b['warm_s'] / c['warm_s']:.1f}x; cost rel diff {(c['cold_cost'] - b['cold_cost']) / b['cold_cost']:+.1e}, "
              f"max |dq| {math.degrees(dq):.1e} deg   (targets: cold < 1 s, warm < 0.3 s)", flush=True)
    args = ["--method", "collocation", "--to", "20,10", "--intervals", "100"]
    fast = _end_to_end(args)
    base = _end_to_end(args + ["--symbolic"])
    spline = _end_to_end(["--to", "20,10"])
    print(f"  end to end, new process, caches warm, best of 3: plan --method collocation --intervals 100: {fast:.2f} s "
          f"(target < 2 s); with --symbolic (today's NLP) {base:.2f} s ({base / fast:.1f}x)")
    print(f"  plan --method spline (plots included): {spline:.2f} s (target < 1.5 s)", flush=True)


if __name__ == "__main__":
    main()
