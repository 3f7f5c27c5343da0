"""Direct collocation on the real ankle-foot model (relaxed-patient dynamics f_rhs_passive with
ligament states) and the real platform: convergence, boundary conditions, dynamics defects,
limits (an active force limit too), warm re-solve, consistency with the exact ligament law,
Hermite-Simpson, a cycle, a hold, and the CLI plan (written only when the solve converged)."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from optimize import collocation as C

TARGET = (math.radians(15), math.radians(8))


def _xdot(model, platform, x, F):
    from biomech.kinematics import euler_xyz_from_R
    th = euler_xyz_from_R(np.asarray(model.f_foot_rotation(x[0:2])))
    Jw = np.asarray(platform.f_kinematics(th, platform.geometry.centre)[2])
    return np.asarray(model.f_rhs_passive(x, np.r_[0, 0, 0, Jw.T @ F], model.p_nominal)[0]).ravel()


@pytest.fixture(scope="module")
def solved(model, platform):
    ex = C.point_to_point((0, 0), TARGET, 2.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=30))
    return pr, pr.solve(ex)


def test_converges_with_boundary_conditions_and_dynamics(solved, model, platform):
    pr, r = solved
    assert r.success, r.status
    assert r.x.shape == (31, 4 + model.n_lig)  # ligament states kept by default
    np.testing.assert_allclose(r.q[0], 0, atol=1e-7)
    np.testing.assert_allclose(r.q[-1], TARGET, atol=1e-7)
    np.testing.assert_allclose(r.qdot[[0, -1]], 0, atol=1e-7)
    np.testing.assert_allclose(r.x[0, 4:], 0, atol=1e-9)  # relaxed at the start
    assert np.max(np.abs(r.x[:, 4:])) > 1e-5  # the ligament states do move
    # trapezoidal defects, recomputed from the NLP's model (the default model with the smooth
    # ligament law of CollocationSettings.ligament_smoothing) and the platform Jacobian
    assert pr.model.ligament_smoothing == pr.settings.ligament_smoothing > 0
    h = r.t[1] - r.t[0]
    f = np.array([_xdot(pr.model, platform, x, F) for x, F in zip(r.x, r.forces)])
    defect = r.x[1:] - r.x[:-1] - h / 2 * (f[1:] + f[:-1])
    assert np.max(np.abs(defect[:, :4])) < 1e-6
    assert np.max(np.abs(defect[:, 4:])) < 1e-9  # metres
    assert r.cost < r.cost_initial  # better than the minimum-jerk straight line


def test_stroke_and_force_limits_hold(solved, platform):
    pr, r = solved
    lim = C.Limits()
    assert np.max(np.abs(r.forces)) <= lim.actuator_force_max_N + 1e-6
    from biomech.kinematics import euler_xyz_from_R
    g = platform.geometry
    for q in r.q:
        L = platform.lengths(euler_xyz_from_R(np.asarray(pr.model.f_foot_rotation(q))))
        assert np.all(L >= g.length_min - 1e-8) and np.all(L <= g.length_max + 1e-8)
    assert np.max(np.abs(r.qdot)) <= lim.velocity_max_rad_s + 1e-6


def test_the_optimum_holds_with_the_exact_ligament_law(solved, model):
    pr, r = solved
    e = r.stats["exact_law"]
    assert e["ligament_smoothing"] == pr.settings.ligament_smoothing
    # the motion re-evaluated with the exact law: same tensions to a fraction of a newton, same cost
    # to 1 %, and the robot's forces need a change of less than 1 % to produce it
    # ligaments are loaded along this motion (with the literature tissue data of data/attachments.yaml
    # and data/model.yaml the largest tension on the way to (15, 8) deg is ~14 N)
    assert e["max_tension_N"] > 10
    assert e["max_tension_diff_N"] < 1.0
    assert abs(e["tension_cost_rel_diff"]) < 1e-2
    assert e["max_force_diff_N"] < 1e-2 * e["max_force_N"]
    # independently: the exact model's tensions at the NLP's states differ by at most the smoothing
    # offset A (e^{B w/2} - 1) of the parallel and the serial spring
    w = np.zeros(6)
    t_s = np.array([np.asarray(pr.model.f_rhs_passive(x, w, model.p_nominal)[1]).ravel() for x in r.x])
    t_e = np.array([np.asarray(model.f_rhs_passive(x, w, model.p_nominal)[1]).ravel() for x in r.x])
    p = model.p_nominal
    bound = 2 * np.max(p[1:3 * model.n_lig:3] * (np.exp(p[2:3 * model.n_lig:3] * pr.settings.ligament_smoothing / 2) - 1))
    assert np.all(t_s >= t_e - 1e-9) and np.max(t_s - t_e) <= bound


def test_an_active_force_limit_is_respected(solved):
    pr, r = solved
    F_lim = 0.9 * np.max(np.abs(r.forces))
    r2 = pr.solve(limits=C.Limits(actuator_force_max_N=F_lim), warm_start=False)
    assert r2.success, r2.status
    assert np.max(np.abs(r2.forces)) <= F_lim * (1 + 1e-6)  # Ipopt relaxes bounds by ~1e-8 (scaled)
    assert np.sum(np.abs(r2.forces) > F_lim * (1 - 1e-4)) >= 2  # the limit is active
    assert r2.cost > r.cost  # a binding limit costs something
    np.testing.assert_allclose(r2.q[-1], TARGET, atol=1e-7)


def test_warm_re_solve_for_a_new_target_needs_fewer_iterations(solved):
    pr, r = solved
    ex = pr.exercise.with_points([(0, 0), (math.radians(17), math.radians(6))])
    r_warm = pr.solve(ex)
    r_cold = pr.solve(ex, warm_start=False)
    assert r_warm.success and r_cold.success and r_warm.stats["warm_start"]
    np.testing.assert_allclose(r_warm.q[-1], ex.points[-1], atol=1e-7)
    # a warm start never costs iterations (with the literature tissue data the cold solve of this
    # nearby target already takes as few, 12)
    assert r_warm.iterations <= r_cold.iterations
    assert r_warm.cost == pytest.approx(r_cold.cost, rel=1e-3)


def test_hermite_simpson_agrees_with_trapezoidal(solved, model, platform):
    pr_t, r_t = solved
    ex = C.point_to_point((0, 0), TARGET, 2.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=20, scheme="hermite-simpson"))
    r = pr.solve(ex)
    assert r.success, r.status
    np.testing.assert_allclose(r.q[[0, -1]], [(0, 0), TARGET], atol=1e-7)
    np.testing.assert_allclose(r.qdot[[0, -1]], 0, atol=1e-7)
    # Hermite-Simpson defects (midpoint interpolation and Simpson's rule) from the NLP's model
    h = r.t[1] - r.t[0]
    f = np.array([_xdot(pr.model, platform, x, F) for x, F in zip(r.x, r.forces)])
    fm = np.array([_xdot(pr.model, platform, x, F) for x, F in zip(r.x_mid, r.forces_mid)])
    d_mid = r.x_mid - (r.x[1:] + r.x[:-1]) / 2 - h / 8 * (f[:-1] - f[1:])
    d_simp = r.x[1:] - r.x[:-1] - h / 6 * (f[:-1] + 4 * fm + f[1:])
    for d in (d_mid, d_simp):
        assert np.max(np.abs(d[:, :4])) < 1e-6 and np.max(np.abs(d[:, 4:])) < 1e-9
    # the limits hold between the nodes too
    v_max = C.Limits().velocity_max_rad_s
    assert np.max(np.abs(np.r_[r.qdot, r.x_mid[:, 2:4]])) <= v_max + 1e-6
    # both transcriptions approximate one continuous optimum
    assert r.cost == pytest.approx(r_t.cost, rel=0.05)
    assert abs(r.stats["exact_law"]["tension_cost_rel_diff"]) < 1e-2


def test_cyclic_circumduction(model, platform):
    A = (math.radians(12), math.radians(8))
    ex = C.cyclic("circumduction", A, 4.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=32))
    r = pr.solve(ex)
    assert r.success, r.status
    np.testing.assert_allclose(r.x[0, :4], r.x[-1, :4], atol=1e-7)  # periodic q, q̇
    np.testing.assert_allclose(r.x[0, 4:], 0, atol=1e-9)  # the first cycle starts relaxed
    for node, pt in zip(pr.wp_nodes, ex.points):
        np.testing.assert_allclose(r.q[node], pt, atol=1e-7)
    # it goes round: the polar angle about the centre sweeps 2 pi once
    ang = np.unwrap(np.arctan2(r.q[:, 1] / A[1], r.q[:, 0] / A[0]))
    assert ang[-1] - ang[0] == pytest.approx(2 * np.pi, abs=1e-6)
    assert np.max(np.abs(r.qdot)) <= C.Limits().velocity_max_rad_s + 1e-6
    assert r.cost < r.cost_initial


def test_hold_at_end_range_relaxes_the_ligaments(model, platform):
    target = (math.radians(20), math.radians(10))
    ex = C.hold_at_end_range((0, 0), target, 1.5, 1.5)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=30))
    r = pr.solve(ex)
    assert r.success, r.status
    hold = r.t >= 1.5 - 1e-9
    np.testing.assert_allclose(r.q[hold], np.tile(target, (hold.sum(), 1)), atol=1e-7)
    np.testing.assert_allclose(r.qdot[hold], 0, atol=1e-7)
    # at a fixed pose δ1 is constant, so a stretched serial spring relaxes (5.6): δ2 falls at every node,
    # and the robot's holding forces change with it
    d2 = r.x[hold, 4:]
    stretched = d2[0] > 1e-5
    assert stretched.any()
    assert np.all(np.diff(d2[:, stretched], axis=0) < 0)
    assert np.max(np.abs(r.forces[hold][-1] - r.forces[hold][0])) > 1e-3


def test_cli_collocation_plan_for_20_10_is_loadable(tmp_path):
    # the request of issue 4: (0,0) -> (20,10) deg in 3 s
    out = tmp_path / "plan.json"
    cmd = [sys.executable, "-c", "from anklerehab.cli import main; main()", "plan", "--method", "collocation",
           "--to", "20,10", "--duration", "3", "--out", str(out), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["status"] == "Solve_Succeeded" and summary["cost_initial"] > summary["cost_final"] > 0
    np.testing.assert_allclose(summary["end_deg"], [20, 10], atol=1e-5)
    assert abs(summary["exact_law"]["tension_cost_rel_diff"]) < 1e-2
    from plans.format import load_plan
    plan = load_plan(out)
    assert plan["trajectory"]["time_s"][-1] == pytest.approx(3.0, abs=0.01)
    assert plan["provenance"]["solver"]["exact_law"]["ligament_smoothing"] > 0


def test_a_plan_that_did_not_converge_is_not_written(tmp_path, model, monkeypatch):
    import functools

    from anklecore.errors import SolverError
    from anklerehab.commands.plan import run_plan
    out = tmp_path / "plan.json"
    # Ipopt stopped after 2 iterations: not converged, nothing written
    monkeypatch.setattr(C, "CollocationSettings", functools.partial(C.CollocationSettings, max_iter=2))
    with pytest.raises(SolverError, match="did not converge"):
        run_plan((0.0, 0.0), (math.radians(20), math.radians(10)), method="collocation", duration=2.0,
                 out=out, model=model, plots=False)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_an_unreachable_move_is_refused_before_the_solve(tmp_path, model):
    from anklecore.errors import AnkleRehabError
    from anklerehab.commands.plan import run_plan
    out = tmp_path / "plan.json"
    # 20 deg in 0.3 s needs more than the 60 deg/s velocity limit (and 600 deg/s^2: >= 0.433 s)
    with pytest.raises(AnkleRehabError, match=r"theta_a from 0.0 to 20.0 deg in 0.3 s is unreachable: it needs at least 0.433 s"):
        run_plan((0.0, 0.0), (math.radians(20), math.radians(10)), method="collocation", duration=0.3,
                 out=out, model=model)
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize("distance_deg", [1.0, 6.0, 20.0, 60.0])
def test_minimum_move_time_is_the_bang_bang_motion(distance_deg):
    v, a = math.radians(60.0), math.radians(600.0)
    d = math.radians(distance_deg)
    T = C.minimum_move_time(d, v, a, from_rest=True)
    # the fastest rest-to-rest motion: full acceleration, coast at the top speed if reached, full braking
    t = np.linspace(0.0, T, 200001)
    qd = np.minimum(np.minimum(a * t, a * (T - t)), v)
    assert np.trapezoid(qd, t) == pytest.approx(d, rel=1e-6)
    assert C.minimum_move_time(d, v, a, from_rest=False) == pytest.approx(d / v)
    # no faster profile: a shorter time cannot cover d under both limits
    t2 = np.linspace(0.0, 0.99 * T, 200001)
    assert np.trapezoid(np.minimum(np.minimum(a * t2, a * (0.99 * T - t2)), v), t2) < d
