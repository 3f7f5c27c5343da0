"""Benchmarks of optimize/: the Table 6.3 problem (ours: Ipopt with exact CasADi derivatives vs
scipy SLSQP with finite-difference gradients, the approach of the thesis's fmincon, on the identical
cost function, start and constraints), and collocation N = 100 cold vs warm re-solve."""
from __future__ import annotations

import math
import time

import numpy as np


def bench_table63(model):
    from scipy.optimize import minimize

    from optimize import spline_problem as SP

    t0 = time.perf_counter()
    pr = SP.SplinePathProblem(model)
    build = time.perf_counter() - t0
    res = pr.solve()
    par = pr.parameters(SP.TABLE_6_3_START, SP.TABLE_6_3_END, SP.TABLE_6_3_WEIGHTS)
    lbx, ubx = pr.bounds(SP.TABLE_6_3_START, SP.TABLE_6_3_END)
    f = lambda x: float(pr.f_cost(x, par))  # noqa: E731  identical cost
    # identical constraints, as numeric functions of z
    nlp_g = pr.solver.get_function("nlp_g")
    gf = lambda x: np.asarray(nlp_g(x, par)).ravel()  # noqa: E731
    # only the finite sides (an infinite bound would give inf - inf = nan in SLSQP's differences)
    up, lo = np.isfinite(pr.ubg), np.isfinite(pr.lbg)
    cons = [{"type": "ineq", "fun": lambda x: (pr.ubg - gf(x))[up]},
            {"type": "ineq", "fun": lambda x: (gf(x) - pr.lbg)[lo]}]
    z0 = pr.decision_from_keypoints(res.keypoints_initial)
    t0 = time.perf_counter()
    sl = minimize(f, z0, method="SLSQP", bounds=list(zip(lbx, ubx)), constraints=cons,
                  options={"maxiter": 300, "ftol": 1e-9})
    t_slsqp = time.perf_counter() - t0
    return {"build_s": build, "ours_s": res.solve_time_s, "ours_iter": res.iterations, "ours_cost": res.cost_final,
            "ours_status": res.status, "C0": res.cost_initial, "slsqp_s": t_slsqp, "slsqp_iter": int(sl.nit),
            "slsqp_cost": float(sl.fun), "slsqp_success": bool(sl.success), "end_deg": np.degrees(res.end_rad).tolist()}


def bench_collocation(model, N=100):
    from optimize import collocation as C
    from robot_interface.platform import default_platform

    plat = default_platform()[1]
    ex = C.point_to_point((0.0, 0.0), (math.radians(20), math.radians(10)), 3.0)
    t0 = time.perf_counter()
    pr = C.CollocationProblem(model, plat, ex, C.CollocationSettings(n_intervals=N))
    build = time.perf_counter() - t0
    cold = pr.solve(ex)
    warm = pr.solve(ex.with_points([(0.0, 0.0), (math.radians(15), math.radians(5))]))
    return {"build_s": build, "cold_s": cold.solve_time_s, "cold_iter": cold.iterations, "cold_status": cold.status,
            "warm_s": warm.solve_time_s, "warm_iter": warm.iterations, "warm_status": warm.status}


def main() -> None:
    from biomech.model import build_default_model

    model = build_default_model()
    r = bench_table63(model)
    print("Table 6.3 key-point problem (full default model)")
    print(f"  ours  (Ipopt, exact gradients): {r['ours_s']:.3f} s, {r['ours_iter']} it, C0 = {r['C0']:.5g}, "
          f"Cf = {r['ours_cost']:.5g} ({r['ours_status']}); NLP build {r['build_s']:.2f} s")
    print(f"  SLSQP (finite differences)    : {r['slsqp_s']:.3f} s, {r['slsqp_iter']} it, Cf = {r['slsqp_cost']:.5g} "
          f"(success {r['slsqp_success']})")
    print(f"  speed-up SLSQP/ours: {r['slsqp_s'] / r['ours_s']:.1f}x   (target: ours < 0.5 s, >= 20x)")
    c = bench_collocation(model)
    print("Collocation N = 100, trapezoidal, full model")
    print(f"  build {c['build_s']:.2f} s; cold {c['cold_s']:.2f} s ({c['cold_iter']} it, {c['cold_status']}); "
          f"warm re-solve {c['warm_s']:.2f} s ({c['warm_iter']} it, {c['warm_status']}); "
          f"cold/warm {c['cold_s'] / max(c['warm_s'], 1e-9):.1f}x")


if __name__ == "__main__":
    main()
