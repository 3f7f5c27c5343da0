"""The coupled foot + platform plant: simulated time at a 1 ms step (control period 1 ms) with all 11
ligaments and 10 muscles, joint-space PD holding neutral then a slow sinusoid. Symbolic (C++) versus
Python user functions for the foot's force elements; prints both wall times, their ratio and the
real-time factor (target: the full plant >= 10x faster than real time).

Run: python -m bench plant   (or python bench/bench_plant.py [seconds])
"""
from __future__ import annotations

import sys
import time

import numpy as np

from robot_interface.plant import CoupledPlant, JointSpacePD, PlantConfig, hold_then_sinusoid

DURATION_S = 10.0
STEP_S = 1e-3


def _run(user_functions: str, duration: float) -> tuple[float, object]:
    plant = CoupledPlant(PlantConfig(user_functions=user_functions, step=STEP_S))
    controller = JointSpacePD(plant, hold_then_sinusoid(hold=1.0, amplitude_deg=(15.0, 8.0, 0.0), period=4.0))
    t0 = time.perf_counter()
    log = plant.simulate(controller, duration, control_period=STEP_S)
    return time.perf_counter() - t0, log


def main(duration: float = DURATION_S) -> dict:
    results = {}
    logs = {}
    for uf in ("symbolic", "python"):
        wall, log = _run(uf, duration)
        results[uf] = wall
        logs[uf] = log
        print(f"{uf:>8} user functions: {duration:.1f} s simulated in {wall:.2f} s wall "
              f"(real-time factor {duration / wall:.3f}x, {wall / (duration / STEP_S) * 1e6:.0f} us per 1 ms step)",
              flush=True)
    ratio = results["python"] / results["symbolic"]
    same = float(np.max(np.abs(logs["python"].ee_euler_xyz - logs["symbolic"].ee_euler_xyz)))
    print(f"ratio python / symbolic: {ratio:.2f}x; max EE angle difference between the two: {np.rad2deg(same):.2e} deg")
    rt = duration / results["symbolic"]
    print(f"real-time factor of the full plant (symbolic): {rt:.3f}x  (target >= 10x: {'met' if rt >= 10 else 'NOT met'})")
    return {"symbolic_s": results["symbolic"], "python_s": results["python"], "ratio": ratio, "real_time_factor": rt}


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else DURATION_S)
