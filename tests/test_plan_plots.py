"""The spline plan's figures: rendered by a helper process started before the solve, or in the
plan's own process when the helper cannot start or fails; the same three PNGs either way, written
only with the plan, and no helper is left running when a plan fails."""
from __future__ import annotations

import math

import numpy as np
import pytest

from anklecore.errors import AnkleRehabError
from anklerehab import plan_plots
from anklerehab.commands import plan as plan_cmd

TARGET = (math.radians(20.0), math.radians(10.0))


def _pngs(paths):
    from PIL import Image

    sizes = []
    for p in paths:
        with Image.open(p) as im:
            pixels = np.asarray(im.convert("L"))
        assert pixels.std() > 5, f"{p}: a blank figure"
        sizes.append(im.size)
    return sizes


@pytest.fixture()
def workers(monkeypatch):
    """Every PlotWorker a plan starts, for inspection afterwards."""
    started = []
    real = plan_plots.PlotWorker

    class Recorded(real):
        def __init__(self):
            super().__init__()
            started.append(self)

    monkeypatch.setattr(plan_plots, "PlotWorker", Recorded)
    return started


def test_the_helper_draws_the_three_figures(tmp_path, model, workers):
    summary = plan_cmd.run_plan((0.0, 0.0), TARGET, model=model, out=tmp_path / "plan.json")
    assert [p.rsplit("_", 1)[1] for p in summary["plots"]] == ["path.png", "cost.png", "loads.png"]
    assert len(workers) == 1 and workers[0].sent and workers[0]._proc.returncode == 0   # the helper's, exited cleanly
    _pngs(summary["plots"])


def test_without_the_helper_the_plan_draws_the_same_figures_itself(tmp_path, model, monkeypatch):
    """A helper that cannot start (no such interpreter) or that fails: the figures are still written,
    with the same sizes as the helper's."""
    by_helper = plan_cmd.run_plan((0.0, 0.0), TARGET, model=model, out=tmp_path / "a.json")["plots"]
    monkeypatch.setattr(plan_plots.sys, "executable", str(tmp_path / "no-such-python"))
    itself = plan_cmd.run_plan((0.0, 0.0), TARGET, model=model, out=tmp_path / "b.json")["plots"]
    assert _pngs(itself) == _pngs(by_helper)

    monkeypatch.undo()

    def broken(self, timeout_s=plan_plots.WORKER_TIMEOUT_S):
        self.close()
        raise RuntimeError("helper crashed")

    monkeypatch.setattr(plan_plots.PlotWorker, "images", broken)
    again = plan_cmd.run_plan((0.0, 0.0), TARGET, model=model, out=tmp_path / "c.json")["plots"]
    assert _pngs(again) == _pngs(by_helper)


def test_a_failed_plan_leaves_no_helper_running_and_no_figures(tmp_path, model, workers):
    with pytest.raises(AnkleRehabError, match="cannot reach"):
        plan_cmd.run_plan((0.0, 0.0), (math.radians(40), math.radians(25)), model=model, out=tmp_path / "x.json")
    assert len(workers) == 1 and workers[0]._proc.poll() is not None
    assert not list(tmp_path.iterdir())


def test_a_plan_refused_after_its_solve_writes_no_figures(tmp_path, model, workers):
    """The figures' data reach the helper right after the solve; a plan refused after that (a
    duration the actuators cannot follow) still writes neither the plan nor its figures."""
    from robot_interface.platform import default_platform
    from standins import FunctionPlatform

    real = default_platform()
    slow = FunctionPlatform(real.lengths, real.jacobian, real.n_links, length_range=real.length_range, speed_max=0.01)
    with pytest.raises(AnkleRehabError, match="top speed"):
        plan_cmd.run_plan((0.0, 0.0), TARGET, duration=2.0, model=model, platform=slow, out=tmp_path / "x.json")
    assert len(workers) == 1 and workers[0].sent and workers[0]._proc.poll() is not None
    assert not list(tmp_path.iterdir())


def test_the_helper_refuses_what_is_not_plot_data():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "anklerehab.plan_plots"], input=__import__("pickle").dumps({"a": 1}),
                       capture_output=True, timeout=120)
    assert r.returncode == 2 and b"expected PlotData" in r.stderr
