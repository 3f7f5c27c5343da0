"""The spline plan's three figures (thesis Fig 6.12a/b and 6.13 analogues), drawn from plain numbers.

``plan`` computes the numbers (``PlotData``, from the model's CasADi functions) and has them drawn
by a helper process (``PlotWorker``) that it starts before it builds the problem: the helper
imports matplotlib (~0.5 s) on the second core while the main process solves, and draws while the
main process times the path and writes the plan. The helper returns PNG bytes; ``plan`` writes them
(each atomically) only once the plan itself is saved, so a refused plan leaves no figures.
``render`` is the one definition of the figures; without the helper (it failed to start or to
draw) ``plan`` renders them in its own process.
"""
from __future__ import annotations

import io
import os
import pickle
import subprocess
import sys
import threading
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


def render(data: PlotData) -> dict:
    """The three PNGs of ``data``: {file path: PNG bytes}."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = {}

    def keep(figure, path):
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png", dpi=110)
        images[str(path)] = buffer.getvalue()
        plt.close(figure)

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
    keep(fig, data.files[0])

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
    keep(fig, data.files[1])
    axes[0].set_ylabel("tension (N)")
    axes[1].set_ylabel("reaction moment (Nm)")
    axes[1].set_xlabel("path length γ (deg)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[1].legend(fontsize=7, ncol=2)
    for a in axes:
        a.grid(alpha=0.3)
    keep(fig2, data.files[2])
    return images


def write(images: dict) -> list[str]:
    """Write ``render``'s PNGs, each atomically; their paths."""
    from anklecore.io import atomic_write

    for path, png in images.items():
        with atomic_write(path, "wb") as handle:
            handle.write(png)
    return list(images)


class PlotWorker:
    """A helper process that imports matplotlib at once and renders one ``PlotData`` when sent it."""

    def __init__(self) -> None:
        env = dict(os.environ, MPLBACKEND="Agg")
        self._proc = subprocess.Popen([sys.executable, "-m", "anklerehab.plan_plots"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        self._sender = None

    def send(self, data: PlotData) -> None:
        """Hand ``data`` to the helper and return at once (the pipe is written by a thread: the
        helper reads only once matplotlib is imported)."""
        payload = pickle.dumps(data)

        def write():
            try:
                with self._proc.stdin as pipe:
                    pipe.write(payload)
            except (BrokenPipeError, OSError, ValueError):  # a helper that died: images() reports it
                pass

        self._sender = threading.Thread(target=write, daemon=True)
        self._sender.start()

    @property
    def sent(self) -> bool:
        return self._sender is not None

    def images(self, timeout_s: float = WORKER_TIMEOUT_S) -> dict:
        """The helper's ``render`` of what was sent; RuntimeError (with its message) if it failed."""
        self._sender.join(timeout_s)
        self._proc.stdin = None  # closed by the sender: communicate() must not flush it
        try:
            out, err = self._proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.close()
            raise RuntimeError(f"the plot helper did not finish within {timeout_s:g} s") from None
        if self._proc.returncode != 0:
            lines = err.decode(errors="replace").strip().splitlines()
            raise RuntimeError(lines[-1] if lines else f"the plot helper exited with {self._proc.returncode}")
        try:
            images = pickle.loads(out)
        except (pickle.UnpicklingError, EOFError, ValueError) as exc:
            raise RuntimeError(f"the plot helper's answer is unreadable ({exc})") from None
        if not isinstance(images, dict) or not all(isinstance(v, bytes) for v in images.values()):
            raise RuntimeError("the plot helper returned no images")
        return images

    def close(self) -> None:
        """Stop the helper if it is still running (the plan failed before its figures)."""
        if self._proc.returncode is None:  # not finished through images()
            self._proc.kill()
            if self._sender is not None:
                self._sender.join(5.0)
                self._proc.stdin = None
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
    sys.stdout.buffer.write(pickle.dumps(plan_plots.render(data)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
