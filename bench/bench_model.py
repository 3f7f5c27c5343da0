"""Minimal-norm wrench plus tensions at 10 000 poses: one mapped casadi.Function call against a
per-pose Python loop over the same Function (the issue's baseline)."""
from __future__ import annotations

import time

import numpy as np

from biomech.model import build_default_model

N_POSES = 10_000


def main() -> None:
    model = build_default_model()
    rng = np.random.default_rng(0)
    poses = rng.uniform(model.q_lower * 0.9, model.q_upper * 0.9, size=(N_POSES, 2))
    p = model.p_nominal
    mapped = model.f_static.map(N_POSES, "thread", 2)
    mapped(poses[:10].T.repeat(N_POSES // 10, axis=1), p)  # warm-up (first call allocates)

    start = time.perf_counter()
    out = mapped(poses.T, p)
    t_map = time.perf_counter() - start
    wrench_map = np.asarray(out[3]).T

    start = time.perf_counter()
    wrench_loop = np.empty((N_POSES, 6))
    for i, q in enumerate(poses):
        wrench_loop[i] = np.asarray(model.f_static(q, p)[3]).ravel()
    t_loop = time.perf_counter() - start

    assert np.allclose(wrench_map, wrench_loop, rtol=1e-9, atol=1e-9), "mapped and looped results differ"
    print(f"wrench + tensions at {N_POSES} poses ({model.n_lig} ligaments, {model.n_mus} muscles)")
    print(f"  mapped casadi.Function (2 threads): {t_map * 1e3:8.1f} ms  ({t_map / N_POSES * 1e6:.1f} us/pose)")
    print(f"  per-pose Python loop:               {t_loop * 1e3:8.1f} ms  ({t_loop / N_POSES * 1e6:.1f} us/pose)")
    print(f"  ratio loop/mapped: {t_loop / t_map:.1f}x")


if __name__ == "__main__":
    main()
