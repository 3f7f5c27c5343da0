"""Per-step time of the control step: FK + Jacobian + impedance law + null-space force (one
code-generated CasADi function) and the MIMO force law (gain matrix for the pose, one inner step),
against a naive baseline: the same casadi.Function called per step without code generation.
Target: p99 <= 75 us. Run: python -m bench.bench_control_step"""
from __future__ import annotations

import time

import numpy as np


def _time(fn, n):
    out = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        out[k] = (time.perf_counter_ns() - t0) / 1e3
    return out


def main(n: int = 5000) -> dict:
    from robot_interface.impedance import CascadeController, ImpedanceController, thesis_trajectory
    from robot_interface.platform import default_platform
    from robot_interface.platform_dynamics import PlatformDynamics

    data, plat = default_platform()
    dyn = PlatformDynamics(plat, data.dynamics)
    t = np.arange(n) * 0.003
    th_d, thd_d = thesis_trajectory(t)
    th_d *= 0.5
    L = plat.evaluate_batch(th_d)["l"]
    results = {}
    for name, compiled in (("naive casadi.Function", False), ("generated code", True)):
        try:
            c = CascadeController(ImpedanceController(plat, dyn, compiled=compiled))
        except Exception as exc:  # noqa: BLE001  (no C compiler)
            print(f"{name}: unavailable ({exc})")
            continue
        c.reset(th_d[0])
        F = np.zeros(4)

        def step(k, c=c):
            c.outer_step(L[k], th_d[k], thd_d[k])   # FK, J, impedance, null space, MIMO gain matrix
            c.inner_step(F)                          # MIMO force law

        _time(step, 200)                             # warm-up
        c.reset(th_d[0])
        us = _time(step, n)
        results[name] = {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
                         "max_us": float(us.max())}
    for name, r in results.items():
        print(f"{name:24s} p50 {r['p50_us']:8.1f} us   p99 {r['p99_us']:8.1f} us   max {r['max_us']:8.1f} us")
    if len(results) == 2:
        a, b = results["naive casadi.Function"], results["generated code"]
        print(f"speed-up (p99): {a['p99_us'] / b['p99_us']:.1f}x; target p99 <= 75 us: "
              f"{'met' if b['p99_us'] <= 75 else 'NOT met'}")
    return results


if __name__ == "__main__":
    main()
