"""Benchmark: the thesis's sensitivity analysis (2000 samples x 2 poses plus the full gradient matrix)
with optimize.sensitivity (vectorised CasADi map, exact Jacobian) against a straightforward loop that
calls the model's ``f_static`` once per sample and uses +-1 % central differences for the gradients
(the thesis's one-at-a-time approach). Prints both times, their ratio and how well the answers agree.

    MPLBACKEND=Agg .venv/bin/python -m bench.bench_sensitivity
"""
from __future__ import annotations

import time

import numpy as np


def _loop_baseline(model, problem, poses, samples):
    """Per-sample Python loop over ``model.f_static`` (the full parameter vector each call)."""
    idx = [model.param_names.index(n) for n in problem.param_names]
    p_full = np.asarray(model.p_nominal, dtype=float).copy()
    wrench = np.empty((len(poses), samples.shape[0], 6))
    for i, q in enumerate(poses):
        for j, row in enumerate(samples):
            p_full[idx] = row
            wrench[i, j] = np.asarray(model.f_static(q, p_full)[3]).ravel()
    p_full[idx] = problem.p_nominal
    grad = np.empty((len(poses), 6, len(idx)))
    for i, q in enumerate(poses):
        w0 = np.asarray(model.f_static(q, p_full)[3]).ravel()
        for k, j in enumerate(idx):
            up, down = p_full.copy(), p_full.copy()
            up[j] *= 1.01
            down[j] *= 0.99
            dw = np.asarray(model.f_static(q, up)[3]).ravel() - np.asarray(model.f_static(q, down)[3]).ravel()
            with np.errstate(divide="ignore", invalid="ignore"):
                grad[i, :, k] = (dw / w0) / 0.02
    return wrench, grad


def main(n_samples: int = 2000, seed: int = 0, repeats: int = 3) -> dict:
    from biomech.model import build_default_model
    from optimize import sensitivity as sens
    from optimize import sensitivity_sweep as sweep

    t0 = time.perf_counter()
    model = build_default_model()
    t_model = time.perf_counter() - t0

    t0 = time.perf_counter()
    problem = sens.problem_from_model(model)
    problem.jacobian_function()  # built once per problem; counted as set-up
    t_setup = time.perf_counter() - t0
    poses = sens.poses_from_degrees(sens.THESIS_POSES_DEG)

    # Best of `repeats` for both (the machine is shared; the minimum is the least disturbed run).
    t_ours = t_loop = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        mc = sens.monte_carlo(problem, poses, n_samples, 0.05, seed)
        grad = sens.gradient_matrix(problem, poses)
        t_ours = min(t_ours, time.perf_counter() - t0)
    for _ in range(repeats):
        t0 = time.perf_counter()
        w_loop, g_fd = _loop_baseline(model, problem, poses, mc.samples)
        t_loop = min(t_loop, time.perf_counter() - t0)

    wi = problem.wrench_indices()
    mc_diff = float(np.max(np.abs(mc.outputs[:, :, wi] - w_loop)))
    rel = grad.relative[:, wi, :]
    finite = np.isfinite(rel) & np.isfinite(g_fd)
    scale = np.maximum(np.abs(rel), 1.0)
    fd_diff = float(np.max(np.abs(rel - g_fd)[finite] / scale[finite])) if finite.any() else float("nan")
    ours_total = t_setup + t_ours
    print(f"model: {len(problem.param_names)} static parameters, build {t_model:.2f} s (shared, not counted)")
    print(f"ours : setup {t_setup:.3f} s (once) + {n_samples} samples x {len(poses)} poses + gradient matrix "
          f"{t_ours:.3f} s (best of {repeats}, {sweep.local_threads()} threads) = {ours_total:.3f} s (target < 2 s)")
    print(f"loop : per-sample f_static calls + central differences {t_loop:.3f} s (best of {repeats})")
    print(f"ratio: loop / ours = {t_loop / ours_total:.1f}x (excluding setup: {t_loop / t_ours:.1f}x)")
    print(f"agreement: max |wrench difference| {mc_diff:.2e}; exact vs +-1 % central-difference gradients, "
          f"max relative difference {fd_diff:.2e} (the FD truncation error of the exponential laws)")
    return {"ours_s": ours_total, "ours_run_s": t_ours, "setup_s": t_setup, "loop_s": t_loop,
            "ratio": t_loop / ours_total, "max_wrench_diff": mc_diff, "max_gradient_diff": fd_diff}


if __name__ == "__main__":
    main()
