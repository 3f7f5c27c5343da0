"""Direct collocation on the real ankle-foot model (relaxed-patient dynamics f_rhs_passive with
ligament states) and the real platform: convergence, boundary conditions, dynamics defects,
limits, warm re-solve, and the CLI plan."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from optimize import collocation as C

TARGET = (math.radians(15), math.radians(8))


@pytest.fixture(scope="module")
def model():
    from biomech.model import build_default_model
    return build_default_model()


@pytest.fixture(scope="module")
def platform():
    from robot_interface.platform import default_platform
    return default_platform()[1]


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
    # trapezoidal defects, recomputed from the model's own function and the platform Jacobian
    from biomech.kinematics import euler_xyz_from_R
    h = r.t[1] - r.t[0]

    def xdot(x, F):
        th = euler_xyz_from_R(np.asarray(model.f_foot_rotation(x[0:2])))
        Jw = np.asarray(platform.f_kinematics(th, platform.geometry.centre)[2])
        w = np.r_[0, 0, 0, Jw.T @ F]
        return np.asarray(model.f_rhs_passive(x, w, model.p_nominal)[0]).ravel()
    f = np.array([xdot(x, F) for x, F in zip(r.x, r.forces)])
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


@pytest.mark.xfail(strict=True, reason="known: with an active actuator force limit Ipopt stops with "
                   "Error_In_Step_Computation on the real model (see the collocation report)")
def test_an_active_force_limit_is_respected(solved):
    pr, r = solved
    F_lim = 0.9 * np.max(np.abs(r.forces))
    r2 = pr.solve(limits=C.Limits(actuator_force_max_N=F_lim), warm_start=False)
    assert r2.success, r2.status
    assert np.max(np.abs(r2.forces)) <= F_lim + 1e-6


def test_warm_re_solve_for_a_new_target_needs_fewer_iterations(solved):
    pr, r = solved
    ex = pr.exercise.with_points([(0, 0), (math.radians(17), math.radians(6))])
    r_warm = pr.solve(ex)
    r_cold = pr.solve(ex, warm_start=False)
    assert r_warm.success and r_cold.success and r_warm.stats["warm_start"]
    np.testing.assert_allclose(r_warm.q[-1], ex.points[-1], atol=1e-7)
    assert r_warm.iterations < r_cold.iterations
    assert r_warm.cost == pytest.approx(r_cold.cost, rel=1e-3)


def test_cli_collocation_plan_is_loadable(tmp_path):
    out = tmp_path / "plan.json"
    cmd = [sys.executable, "-c", "from anklerehab.cli import main; main()", "plan", "--method", "collocation",
           "--to", "15,8", "--duration", "2", "--out", str(out), "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    assert summary["status"] == "Solve_Succeeded" and summary["cost_initial"] > summary["cost_final"] > 0
    np.testing.assert_allclose(summary["end_deg"], [15, 8], atol=1e-5)
    from optimize.plan import load_plan
    plan = load_plan(out)
    assert plan["trajectory"]["time_s"][-1] == pytest.approx(2.0, abs=0.01)
