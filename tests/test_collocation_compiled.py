"""The compiled collocation NLP (optimize.collocation_compiled) is the same problem as the symbolic
CollocationProblem: the same optimum (cost, trajectory, forces) for a point-to-point move, a cycle
and a hold; its warm re-solve for a new target reaches the cold solve's optimum; the plan command
shows Ipopt's progress unless --json or --quiet. (Stand-in dynamics: the code path is the same for
the full model, whose first compile takes minutes; the bench compares them on the full model.)"""
import math

import casadi as ca
import numpy as np
import pytest

from optimize import collocation as C
from optimize import collocation_compiled as CC
from test_optimize_standins import dynamic_bowl_model

W = {"ATaFL": 1e-4, "mu_A": 1e-2, "mu_S": 1e-2}
N = 24


@pytest.fixture(scope="module")
def model():
    return dynamic_bowl_model()


EXERCISES = {
    "point_to_point": C.point_to_point((0, 0), (math.radians(25), math.radians(12)), 2.0),
    "cycle": C.cycle_from_rest("dorsi_plantar", (math.radians(15), 0.0), 3.0),
    "hold": C.hold_at_end_range((0, 0), (math.radians(20), math.radians(10)), 1.5, 1.0),
}


@pytest.fixture(scope="module", params=sorted(EXERCISES))
def pair(request, model, platform, tmp_path_factory):
    ex = EXERCISES[request.param]
    settings = C.CollocationSettings(n_intervals=N)
    base = C.CollocationProblem(model, platform, ex, settings)
    fast = CC.CompiledCollocationProblem(model, platform, ex, settings)
    return request.param, ex, base, fast, base.solve(ex, weights=W), fast.solve(ex, weights=W)


def test_same_optimum_as_the_symbolic_problem(pair):
    kind, ex, base, fast, rb, rf = pair
    assert rb.success and rf.success, (rb.status, rf.status)
    assert rf.stats["compiled"] and not rb.stats["compiled"]
    assert rf.cost == pytest.approx(rb.cost, rel=1e-6)
    assert rf.cost_initial == pytest.approx(rb.cost_initial, rel=1e-9)  # the same NLP at the same guess
    np.testing.assert_allclose(rf.x, rb.x, atol=1e-6)
    np.testing.assert_allclose(rf.forces, rb.forces, atol=1e-3 * max(1.0, np.max(np.abs(rb.forces))))
    for key in ("tension_cost_exact", "max_tension_N", "max_force_diff_N"):
        assert rf.stats["exact_law"][key] == pytest.approx(rb.stats["exact_law"][key], rel=1e-5, abs=1e-9), key


def test_warm_re_solve_reaches_the_cold_optimum_for_a_new_target(pair, model, platform):
    kind, ex, base, fast, rb, rf = pair
    pts = ex.points.copy()
    pts[1:-1] *= 0.8  # a cycle's smaller amplitude; a move's new target
    pts[-1] = pts[-1] if kind == "cycle" else (math.radians(15), math.radians(5))
    new = ex.with_points(pts)
    warm = fast.solve(new, weights=W)
    assert warm.success and warm.stats["warm_start"]
    cold = CC.CompiledCollocationProblem(model, platform, ex, fast.settings).solve(new, weights=W)
    assert cold.success and not cold.stats["warm_start"]
    assert warm.cost == pytest.approx(cold.cost, rel=1e-5)
    np.testing.assert_allclose(warm.q, cold.q, atol=1e-5)
    np.testing.assert_allclose(warm.q[-1], new.points[-1], atol=1e-8)


def test_progress_reports_every_iteration(model, platform):
    seen = []
    ex = EXERCISES["point_to_point"]
    pr = CC.CompiledCollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=N),
                                       progress=lambda i, f, v: seen.append((i, f, v)))
    r = pr.solve(ex, weights=W)
    assert r.success
    assert [i for i, _, _ in seen] == list(range(len(seen))) and len(seen) == r.iterations + 1
    assert seen[-1][1] == pytest.approx(r.cost, rel=1e-9) and seen[-1][2] < 1e-6


def test_a_different_structure_is_another_library(model, platform):
    s = C.CollocationSettings(n_intervals=N)
    keys = {CC.nlp_key(model, platform, ex, s) for ex in EXERCISES.values()}
    keys.add(CC.nlp_key(model, platform, EXERCISES["hold"], C.CollocationSettings(n_intervals=N + 1)))
    assert len(keys) == 4
    assert CC.node_key(model, platform, s) == CC.node_key(model, platform, C.CollocationSettings(n_intervals=N + 1))


@pytest.mark.parametrize("flags, shown", [((), True), (("--json",), False), (("--quiet",), False)])
def test_plan_command_shows_progress_unless_json_or_quiet(capsys, tmp_path, flags, shown):
    from cli_run import run_cli

    quiet = ("--quiet",) if "--quiet" in flags else ()
    rest = tuple(f for f in flags if f != "--quiet")
    code, out, err = run_cli(capsys, *quiet, "plan", "--method", "collocation", "--to", "10,5", "--intervals", "12",
                             "--out", tmp_path / "p.json", *rest)
    assert code == 0, err
    assert ("collocation: iteration 0, objective" in err) == shown
    assert ("constraint violation" in err) == shown
    if "--json" in flags:
        import json
        summary = json.loads(out)
        assert summary["success"] and summary["plan"].endswith("p.json")


def test_a_model_without_its_compiled_library_is_solved_symbolically_unless_asked(model, platform, tmp_path, caplog):
    """``build_missing=False`` (the CLI without --compile): an empty cache gives the symbolic problem and
    a notice, nothing compiled; asked to build, the compiled problem; then the cached library is used."""
    import logging

    ex, settings = EXERCISES["point_to_point"], C.CollocationSettings(n_intervals=N)
    with caplog.at_level(logging.INFO, logger="optimize.collocation_compiled"):
        lazy = CC.compiled_problem(model, platform, ex, settings, cache_dir=tmp_path, build_missing=False)
    assert type(lazy) is C.CollocationProblem and "not built yet" in caplog.text
    assert not list(tmp_path.glob("collocation_nodes_*.so"))
    built = CC.compiled_problem(model, platform, ex, settings, cache_dir=tmp_path, build_missing=True)
    assert isinstance(built, CC.CompiledCollocationProblem) and list(tmp_path.glob("collocation_nodes_*.so"))
    again = CC.compiled_problem(model, platform, ex, settings, cache_dir=tmp_path, build_missing=False)
    assert isinstance(again, CC.CompiledCollocationProblem)


def test_the_moved_warm_start_meets_the_new_waypoints_and_its_lifting_rows(pair, model, platform):
    """The warm start point moved to a new target: q at every waypoint node is the new waypoint, the
    move starts and ends at rest, and the lifted outputs are the node functions' values there (the
    lifting rows of g vanish); with move_warm_start off it is the previous solution as it is."""
    kind, ex, base, fast, rb, rf = pair
    problem = CC.CompiledCollocationProblem(model, platform, ex, fast.settings)
    assert problem.solve(ex, weights=W).success
    pts = ex.points.copy()
    pts[1:-1] *= 0.8
    pts[-1] = pts[-1] if kind == "cycle" else (math.radians(15), math.radians(5))
    new = ex.with_points(pts)
    pvec = problem._vector(problem._parameter_values(new, C.Limits(), W, None, new.duration_s), "p_", problem._np)
    z = problem.warm_start_point(new, None, pvec[problem._idx["p_W"]])
    X = problem._block(z, "Xs", problem.nx) * problem._sx[:, None]
    for node, point in zip(problem.wp_nodes, new.points):
        np.testing.assert_allclose(X[0:2, node], point, atol=1e-12)
    if not ex.cyclic:
        np.testing.assert_allclose(X[2:4, [0, -1]], 0.0, atol=1e-12)
    # g of the symbolic problem: the same variables and rows, evaluated independently of the library
    g = np.asarray(ca.Function("g", [base.opti.x, base.opti.p], [base.opti.g])(z, pvec)).ravel()
    n_lift = len(problem._sy) * (N + 1)
    assert np.max(np.abs(g[-n_lift:])) < 1e-9
    assert np.max(np.abs(z - problem._last[0])) > 1e-3  # it did move
    problem.move_warm_start = False
    np.testing.assert_array_equal(problem.warm_start_point(new, None, pvec[problem._idx["p_W"]]), problem._last[0])


def test_a_warm_start_that_does_not_converge_gives_way_to_the_next(pair, model, platform, monkeypatch):
    """A warm re-solve tries the previous solution, then the moved one, then the cold start: with
    the warm starts' iteration cap at 1 neither converges, the cold start does, and the result is
    the cold solve's optimum with the iterations of all three attempts."""
    kind, ex, base, fast, rb, rf = pair
    pts = ex.points.copy()
    pts[-1] = pts[-1] if kind == "cycle" else (math.radians(15), math.radians(5))
    pts[1:-1] *= 0.8
    new = ex.with_points(pts)
    cold = CC.CompiledCollocationProblem(model, platform, ex, fast.settings).solve(new, weights=W)
    normal = CC.CompiledCollocationProblem(model, platform, ex, fast.settings)
    normal.solve(ex, weights=W)
    assert normal.solve(new, weights=W).success and normal.last_start == "previous"
    monkeypatch.setattr(CC, "WARM_MAX_ITER", 1)
    capped = CC.CompiledCollocationProblem(model, platform, ex, fast.settings)
    capped.solve(ex, weights=W)
    r = capped.solve(new, weights=W)
    assert r.success and capped.last_start == "cold" and not r.stats["warm_start"]
    assert r.iterations == 2 + cold.iterations
    assert r.cost == pytest.approx(cold.cost, rel=1e-9)


def test_freeing_solved_problems_does_not_crash_the_process(tmp_path):
    """A cold and a warm solve, the library's nlp_g called directly, then every object freed: the
    process ends normally (the NLP library's OpenMP threads once crashed it when casadi unloaded the
    library under them)."""
    import subprocess
    import sys
    from pathlib import Path

    script = """
import gc, math, sys
sys.path.insert(0, {tests!r})
from optimize import collocation as C
from optimize import collocation_compiled as CC
from robot_interface.platform import default_platform
from test_optimize_standins import dynamic_bowl_model
W = {{"ATaFL": 1e-4, "mu_A": 1e-2, "mu_S": 1e-2}}
ex = C.hold_at_end_range((0, 0), (math.radians(20), math.radians(10)), 1.5, 1.0)
pts = ex.points.copy(); pts[-1] = (math.radians(15), math.radians(5))
pr = CC.CompiledCollocationProblem(dynamic_bowl_model(), default_platform(), ex, C.CollocationSettings(n_intervals={n}))
assert pr.solve(ex, weights=W).success and pr.solve(ex.with_points(pts), weights=W).success
pvec = pr._vector(pr._parameter_values(ex, C.Limits(), W, None, ex.duration_s), "p_", pr._np)
pr._nlp["nlp_g"](pr._last[0], pvec)
del pr
gc.collect()
print("freed")
""".format(tests=str(Path(__file__).parent), n=N)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0 and "freed" in r.stdout, (r.returncode, r.stderr[-2000:])
