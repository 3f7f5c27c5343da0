"""The spline plan's three figures (thesis Fig 6.12a/b and 6.13 analogues), drawn from plain numbers.

``plan`` computes the numbers (``PlotData``, from the model's CasADi functions) and draws them in
a helper process (``PlotWorker``) that it starts before it builds the problem: the helper imports
matplotlib (~0.5 s) on the second core while the main process solves, so the figures add about
their drawing time to the command instead of their import too. ``draw`` is the one definition of
the figures; without the helper (it failed to start or to draw) ``plan`` draws in its own process.
"""
from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from dataclasses import dataclass

import numpy as np

#: how long ``plan`` waits for the helper to finish drawing before it draws in its own process
WORKER_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class PathCurves:
    """One path (initial or optimal): the spline and its key points (rad), and along its length γ
    (rad) the instantaneous cost, the weighted ligaments' tensions (N) and the reaction moments'
    magnitudes (N m)."""

    spline_rad: np.ndarray
    keypoints_rad: np.ndarray
    gamma_rad: np.ndarray
    cost: np.ndarray
    tensions_N: dict
    moment_ankle_Nm: np.ndarray
    moment_subtalar_Nm: np.ndarray


@dataclass(frozen=True)
class PlotData:
    cost_initial: float
    cost_final: float
    paths: dict  # "initial" / "optimal" -> PathCurves
    files: tuple  # the three PNGs: path, cost, loads


def draw(data: PlotData) -> list[str]:
    """Write the three PNGs of ``data`` (each atomically) and return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from anklecore.io import save_figure_atomic

    style = {"initial": "--", "optimal": "-"}
    fig, ax = plt.subplots(figsize=(5, 4.5))
    for label, c in data.paths.items():
        ax.plot(np.degrees(c.spline_rad[:, 0]), np.degrees(c.spline_rad[:, 1]), style[label], label=label)
        ax.plot(np.degrees(c.keypoints_rad[:, 0]), np.degrees(c.keypoints_rad[:, 1]), "o", ms=5)
    ax.set_xlabel("θa (deg, +PF)")
    ax.set_ylabel("θs (deg, +INV)")
    ax.set_title(f"Path and key points (C0 = {data.cost_initial:.4g}, Cf = {data.cost_final:.4g})")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure_atomic(fig, data.files[0], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    fig2, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, c in data.paths.items():
        g = np.degrees(c.gamma_rad)
        ax.plot(g, c.cost, style[label], label=label)
        for name, t in c.tensions_N.items():
            axes[0].plot(g, t, style[label], label=f"{name} ({label})")
        axes[1].plot(g, c.moment_ankle_Nm, style[label], label=f"|M_r,A| ({label})")
        axes[1].plot(g, c.moment_subtalar_Nm, style[label], label=f"|M_r,S| ({label})")
    ax.set_xlabel("path length γ (deg)")
    ax.set_ylabel("instantaneous cost [t; μ]ᵀ W [t; μ]")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure_atomic(fig, data.files[1], dpi=110)
    plt.close(fig)
    axes[0].set_ylabel("tension (N)")
    axes[1].set_ylabel("reaction moment (Nm)")
    axes[1].set_xlabel("path length γ (deg)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].legend(fontsize=7, ncol=2)
    for a in axes:
        a.grid(alpha=0.3)
    save_figure_atomic(fig2, data.files[2], dpi=110)
    plt.close(fig2)
    return [str(f) for f in data.files]


class PlotWorker:
    """A helper process that imports matplotlib now and draws one ``PlotData`` when given it."""

    def __init__(self) -> None:
        env = dict(os.environ, MPLBACKEND="Agg")
        self._proc = subprocess.Popen([sys.executable, "-m", "anklerehab.plan_plots"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)

    def draw(self, data: PlotData, timeout_s: float = WORKER_TIMEOUT_S) -> list[str]:
        """The files the helper wrote; raises RuntimeError (with its message) when it did not."""
        try:
            out, err = self._proc.communicate(pickle.dumps(data), timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.close()
            raise RuntimeError(f"the plot helper did not finish within {timeout_s:g} s") from None
        if self._proc.returncode != 0:
            raise RuntimeError(err.decode(errors="replace").strip().splitlines()[-1:] or "the plot helper failed")
        return json.loads(out)

    def close(self) -> None:
        """Stop the helper if it is still running (the plan failed before its figures)."""
        if self._proc.returncode is None:  # not finished through draw
            self._proc.kill()
            self._proc.communicate()


def main() -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401  (imported while the parent solves)

    from anklerehab import plan_plots  # the module the parent pickled from (this one runs as __main__)

    data = pickle.loads(sys.stdin.buffer.read())
    if not isinstance(data, plan_plots.PlotData):
        print("plan_plots: expected PlotData on stdin", file=sys.stderr)
        return 2
    sys.stdout.write(json.dumps(plan_plots.draw(data)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
