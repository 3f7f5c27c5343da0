"""Direct collocation on a 2-DOF stand-in dynamics with the real platform kinematics."""
import math

import numpy as np
import pytest

from anklecore.errors import AnkleRehabError, ModelRangeError
from optimize import collocation as C
from test_optimize_standins import dynamic_bowl_model

W = {"ATaFL": 1e-4, "mu_A": 1e-2, "mu_S": 1e-2}
TARGET = (math.radians(30), math.radians(15))


@pytest.fixture(scope="module")
def model():
    return dynamic_bowl_model()


@pytest.fixture(scope="module", params=C.SCHEMES)
def solved(request, model, platform):
    ex = C.point_to_point((0, 0), TARGET, 2.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=30, scheme=request.param))
    return pr, pr.solve(weights=W)


def test_point_to_point_meets_boundary_conditions_and_dynamics(solved, model):
    pr, r = solved
    assert r.success, r.status
    np.testing.assert_allclose(r.q[0], 0, atol=1e-8)
    np.testing.assert_allclose(r.q[-1], TARGET, atol=1e-8)
    np.testing.assert_allclose(r.qdot[[0, -1]], 0, atol=1e-8)
    # the robot's actuator forces explain the motion: integrate the stand-in dynamics forward
    from scipy.integrate import solve_ivp
    f = lambda t, x: np.asarray(pr.f_dyn(x, r.force_at(t), model.p_nominal)).ravel()  # noqa: E731
    sim = solve_ivp(f, (0, r.t[-1]), r.x[0], t_eval=r.t, rtol=1e-9, atol=1e-11)
    tol = 0.05 if pr.settings.scheme == "trapezoidal" else 0.01  # HS is the more accurate
    assert np.max(np.abs(sim.y[0:2].T - r.q)) < tol


def test_limits_hold(solved, platform):
    pr, r = solved
    lim = C.Limits()
    assert np.max(np.abs(r.qdot)) <= lim.velocity_max_rad_s + 1e-6
    assert np.max(np.abs(r.forces)) <= lim.actuator_force_max_N + 1e-6


def test_warm_re_solve_for_a_new_target_and_velocity_limit(solved):
    pr, r = solved
    ex = pr.exercise.with_points([(0, 0), (math.radians(-15), math.radians(-10))])
    lim = C.Limits(velocity_max_rad_s=0.3)
    r2 = pr.solve(ex, limits=lim, weights=W)
    assert r2.success and r2.stats["warm_start"]
    np.testing.assert_allclose(r2.q[-1], ex.points[-1], atol=1e-8)
    assert np.max(np.abs(r2.qdot)) <= 0.3 + 1e-6


def test_infeasible_limits_are_reported_not_returned_as_success(solved):
    pr, _ = solved
    # 0.05 rad/s cannot cover 30 deg in 2 s: refused before the solve (check_reachable)
    with pytest.raises(AnkleRehabError, match="theta_a from 0.0 to 30.0 deg in 2 s is unreachable: it needs at least 10.5 s"):
        pr.solve(limits=C.Limits(velocity_max_rad_s=0.05), weights=W, warm_start=False)
    # a jerk of 0.01 rad/s^3 moves a resting foot by at most j T^3 / 32 = 2.5 mrad in 2 s: Ipopt's verdict
    r = pr.solve(limits=C.Limits(jerk_max_rad_s3=0.01), weights=W, warm_start=False)
    assert not r.success and r.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def test_bad_limits_and_targets(solved):
    pr, _ = solved
    with pytest.raises(AnkleRehabError, match="velocity_max_rad_s"):
        pr.solve(limits=C.Limits(velocity_max_rad_s=-1), weights=W)
    with pytest.raises(AnkleRehabError, match="unknown ligament"):
        pr.solve(limits=C.Limits(ligament_force_max_N={"XYZ": 10.0}), weights=W)
    with pytest.raises(ModelRangeError, match="outside the allowed range"):
        pr.solve(pr.exercise.with_points([(0, 0), (0, math.radians(60))]), weights=W)


def test_cyclic_and_hold_exercises(model, platform):
    ex = C.cyclic("dorsi_plantar", math.radians(15), 3.0)
    r = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=32)).solve(weights=W)
    assert r.success
    np.testing.assert_allclose(r.x[0, :4], r.x[-1, :4], atol=1e-8)
    assert np.max(r.q[:, 0]) == pytest.approx(math.radians(15), abs=1e-6)
    ex = C.hold_at_end_range((0, 0), TARGET, 1.5, 1.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=25))
    r = pr.solve(weights=W)
    assert r.success
    hold = r.t >= 1.5 - 1e-9
    np.testing.assert_allclose(r.q[hold], np.tile(TARGET, (hold.sum(), 1)), atol=1e-8)


def test_sensitivity_matches_finite_differences_of_re_solves(model, platform):
    ex = C.point_to_point((0, 0), TARGET, 2.0)
    pr = C.CollocationProblem(model, platform, ex, C.CollocationSettings(n_intervals=16, ipopt_tol=1e-10))
    q, J = pr.sensitivity(["scale_m"], weights=W)
    h = 1e-3
    qs = []
    for sgn in (1, -1):
        p = model.p_nominal.copy()
        p[1] += sgn * h
        qs.append(pr.solve(weights=W, p=p, warm_start=False).q)
    fd = (qs[0] - qs[1]) / (2 * h)
    assert np.max(np.abs(J[:, :, 0])) > 1e-2  # the path does depend on the parameter
    np.testing.assert_allclose(J[:, :, 0], fd, atol=1e-5)
