"""The studio's drag update (issue 16: target < 50 ms for one element's curves): a point of the CFL
and of the soleus moved in small steps. Timed: the element's curves alone (``StudioSession.curves``:
the element Function mapped over both sweeps, its rest length by the model's rule, the passive
moment curves), and the whole drag handler (``Studio.drag``: snap to the bone, curves, panel at the
pose, scene and plots pushed to the browser's queue). Baseline: rebuilding the model for every move
(``model_with_attachments``), which is what the curves would cost without the element Function."""
from __future__ import annotations

import statistics
import time

import numpy as np

N_MOVES = 25


def main() -> None:
    from anklerehab.studio.app import Studio
    from anklerehab.studio.session import StudioSession
    from biomech.model import model_with_attachments

    studio = Studio(StudioSession()).start()
    try:
        s = studio.session
        medians = {}
        for name, index in (("CFL", 0), ("SOL", 0)):
            studio.select(name)
            start = s.points_G0(name)[index]
            steps = [start + 1e-3 * np.array([0.0, np.sin(k / 4), np.cos(k / 4) - 1]) for k in range(N_MOVES)]
            s.curves(name)  # the element's Functions compiled (once, cached on disk)
            curve_s = []
            for p in steps:
                pts = s.points_G0(name)
                pts[index] = s.snap(name, index, p)["snapped_G0"]
                curve_s.append(s.curves(name, pts).seconds)
            drag_s = [studio.drag(index, p) for p in steps]
            studio.release(index, start)
            medians[name] = statistics.median(curve_s)
            print(f"{name} ({s.path(name).kind}) point {index}, {N_MOVES} moves:")
            print(f"  curves of the element: median {1e3 * statistics.median(curve_s):6.1f} ms, "
                  f"max {1e3 * max(curve_s):6.1f} ms")
            print(f"  whole drag update:     median {1e3 * statistics.median(drag_s):6.1f} ms, "
                  f"max {1e3 * max(drag_s):6.1f} ms")
        t0 = time.perf_counter()
        model_with_attachments(s.attachments)
        rebuild = time.perf_counter() - t0
        print(f"baseline, rebuilding the model per move: {1e3 * rebuild:6.0f} ms "
              "(ratio rebuild / curves: " + ", ".join(f"{n} {rebuild / t:.0f}x" for n, t in medians.items()) + ")")
    finally:
        studio.stop()


if __name__ == "__main__":
    main()
