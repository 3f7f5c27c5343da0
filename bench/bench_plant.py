"""The coupled foot + platform plant: 10 s simulated at a 1 ms integration step with all 11 ligaments
and 10 muscles, joint-space PD holding neutral then a slow sinusoid.

Force paths for the foot's elements: "compiled" (all elements in one native casadi Function with its
exact Jacobian, applied as joint torques; the plant's default) and the per-element connector path with
"symbolic" (C++) or "python" user functions. Settings, each named in the output:
- Newton relative tolerance: the plant's default 1e-8 and the benchmark's 1e-5 (tests/test_plant_speed.py:
  angles within 2e-4 deg, tensions within 0.2 % of a 1e-9 reference over 1 s);
- control period of the benchmark controller: every 1 ms integration step, and the thesis's 3 ms outer
  loop (the integration step stays 1 ms).
Prints wall times (best of ``repeats``), the real-time factor of each setting, the path ratios and
whether the full plant (compiled) runs >= 10x faster than real time. The target is on wall time; the
process CPU time (best of ``repeats``) and the load average before/after are printed too, because on
a shared machine wall time also counts the waits for a core. Run:
python -m bench plant   (or python bench/bench_plant.py [seconds] [paths, comma separated] [repeats])
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

from robot_interface.plant import CoupledPlant, JointSpacePD, PlantConfig, hold_then_sinusoid

DURATION_S = 10.0
STEP_S = 1e-3
PATHS = ("compiled", "symbolic", "python")
BENCH_TOLERANCE = 1e-5
DEFAULT_TOLERANCE = PlantConfig().newton_tolerance
TARGET = 10.0


def _run(force_path: str, duration: float, tol: float, control_period: float, repeats: int) -> tuple[float, object]:
    plant = CoupledPlant(PlantConfig(force_path=force_path, step=STEP_S, newton_tolerance=tol))
    controller = JointSpacePD(plant, hold_then_sinusoid(hold=1.0, amplitude_deg=(15.0, 8.0, 0.0), period=4.0))
    plant.simulate(controller, 10 * control_period, control_period=control_period)  # warm-up: libraries, caches
    best, cpu, log = np.inf, np.inf, None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        log = plant.simulate(controller, duration, control_period=control_period)
        best, cpu = min(best, time.perf_counter() - t0), min(cpu, time.process_time() - c0)
    return best, cpu, log


def main(duration: float = DURATION_S, paths=PATHS, repeats: int = 3) -> dict:
    cases = []  # (label, path, tolerance, control period, repeats)
    for path in paths:
        if path == "compiled":
            cases += [("compiled", path, DEFAULT_TOLERANCE, STEP_S, repeats),
                      ("compiled", path, BENCH_TOLERANCE, STEP_S, repeats),
                      ("compiled", path, BENCH_TOLERANCE, 3 * STEP_S, repeats)]
        else:  # the connector paths take ~10x longer: one timed run each
            cases += [(path, path, BENCH_TOLERANCE, STEP_S, 1)]
    print(f"coupled plant, {duration:g} s simulated, integration step {STEP_S * 1e3:g} ms, all ligaments and "
          f"muscles; wall time best of {repeats} (compiled) / 1 (connector paths)")
    out, wall, logs = {}, {}, {}
    out["load_average_before"] = os.getloadavg()[0]
    print(f"load average (1 min) before: {out['load_average_before']:.2f} on {os.cpu_count()} cores")
    for label, path, tol, cp, n in cases:
        key = f"{label}_tol{tol:.0e}_control{cp * 1e3:g}ms"
        wall[key], cpu, logs[key] = _run(path, duration, tol, cp, n)
        rt = duration / wall[key]
        out[f"{key}_s"], out[f"{key}_cpu_s"], out[f"{key}_real_time_factor"] = wall[key], cpu, rt
        stop = f"  STOPPED: {logs[key].safety_events[-1]}" if logs[key].stopped else ""
        n_steps = duration / STEP_S
        print(f"{label:>8} force path, Newton tol {tol:.0e}, controller every {cp * 1e3:g} ms: {wall[key]:.2f} s wall, "
              f"real-time factor {rt:.1f}x ({wall[key] / n_steps * 1e6:.0f} us per 1 ms step; CPU {cpu / n_steps * 1e6:.0f} us)"
              f"{stop}", flush=True)
    ref = f"compiled_tol{BENCH_TOLERANCE:.0e}_control1ms"
    for path in ("symbolic", "python"):
        key = f"{path}_tol{BENCH_TOLERANCE:.0e}_control1ms"
        if key in wall and ref in wall:
            diff = np.rad2deg(np.max(np.abs(logs[key].ee_euler_xyz - logs[ref].ee_euler_xyz)))
            out[f"ratio_{path}_compiled"] = wall[key] / wall[ref]
            print(f"ratio {path} / compiled (tol {BENCH_TOLERANCE:.0e}, 1 ms control): {wall[key] / wall[ref]:.1f}x; "
                  f"max EE angle difference {diff:.2e} deg")
    sym, py = (f"{p}_tol{BENCH_TOLERANCE:.0e}_control1ms" for p in ("symbolic", "python"))
    if sym in wall and py in wall:
        out["ratio_python_symbolic"] = wall[py] / wall[sym]
        print(f"ratio python / symbolic user functions: {wall[py] / wall[sym]:.2f}x")
    for cp in (STEP_S, 3 * STEP_S):
        key = f"compiled_tol{BENCH_TOLERANCE:.0e}_control{cp * 1e3:g}ms"
        if key in wall:
            rt = duration / wall[key]
            out[f"real_time_factor_control{cp * 1e3:g}ms"] = rt
            print(f"full plant (compiled, tol {BENCH_TOLERANCE:.0e}), controller every {cp * 1e3:g} ms: {rt:.1f}x real time "
                  f"(target >= {TARGET:g}x: {'met' if rt >= TARGET else 'NOT met'})")
    if ref in wall:
        out["real_time_factor"] = duration / wall[ref]
    out["load_average_after"] = os.getloadavg()[0]
    print(f"load average (1 min) after: {out['load_average_after']:.2f}")
    return out


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S,
         tuple(sys.argv[2].split(",")) if len(sys.argv) > 2 else PATHS,
         int(sys.argv[3]) if len(sys.argv) > 3 else 3)
