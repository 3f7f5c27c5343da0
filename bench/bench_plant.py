"""The coupled foot + platform plant: 10 s simulated at a 1 ms step (control period 1 ms) with all 11
ligaments and 10 muscles, joint-space PD holding neutral then a slow sinusoid. Three force paths for
the foot's elements: the compiled path (all elements in one native casadi Function with its exact
Jacobian, applied as joint torques) and the per-element connector path with Python or symbolic (C++)
user functions. Prints the wall times, the ratios, the real-time factor of each and whether the
full plant (compiled, the plant's default) runs >= 10x faster than real time.

Run: python -m bench plant   (or python bench/bench_plant.py [seconds] [paths, comma separated])
"""
from __future__ import annotations

import sys
import time

import numpy as np

from robot_interface.plant import CoupledPlant, JointSpacePD, PlantConfig, hold_then_sinusoid

DURATION_S = 10.0
STEP_S = 1e-3
PATHS = ("compiled", "symbolic", "python")
TARGET = 10.0


def _run(force_path: str, duration: float) -> tuple[float, object]:
    plant = CoupledPlant(PlantConfig(force_path=force_path, step=STEP_S))
    controller = JointSpacePD(plant, hold_then_sinusoid(hold=1.0, amplitude_deg=(15.0, 8.0, 0.0), period=4.0))
    plant.simulate(controller, 10 * STEP_S, control_period=STEP_S)  # warm-up: compiled libraries, caches
    t0 = time.perf_counter()
    log = plant.simulate(controller, duration, control_period=STEP_S)
    return time.perf_counter() - t0, log


def main(duration: float = DURATION_S, paths=PATHS) -> dict:
    wall, logs = {}, {}
    for path in paths:
        wall[path], logs[path] = _run(path, duration)
        print(f"{path:>8} force path: {duration:.1f} s simulated in {wall[path]:.2f} s wall "
              f"(real-time factor {duration / wall[path]:.2f}x, {wall[path] / (duration / STEP_S) * 1e6:.0f} us per "
              f"1 ms step){'  STOPPED: ' + str(logs[path].safety_events[-1]) if logs[path].stopped else ''}",
              flush=True)
    out = {f"{p}_s": wall[p] for p in paths}
    out.update({f"{p}_real_time_factor": duration / wall[p] for p in paths})
    for a, b in (("python", "symbolic"), ("python", "compiled"), ("symbolic", "compiled")):
        if a in wall and b in wall:
            diff = np.rad2deg(np.max(np.abs(logs[a].ee_euler_xyz - logs[b].ee_euler_xyz)))
            out[f"ratio_{a}_{b}"] = wall[a] / wall[b]
            print(f"ratio {a} / {b}: {wall[a] / wall[b]:.2f}x; max EE angle difference: {diff:.2e} deg")
    if "compiled" in wall:
        rt = duration / wall["compiled"]
        out["real_time_factor"] = rt
        print(f"real-time factor of the full plant (compiled, the default): {rt:.2f}x  "
              f"(target >= {TARGET:g}x: {'met' if rt >= TARGET else 'NOT met'})")
    return out


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S,
         tuple(sys.argv[2].split(",")) if len(sys.argv) > 2 else PATHS)
