"""The torque-driven point-to-point problem of the Moco race (optimize.torque_collocation): its
mesh continuation is a better start for the same NLP, not another problem."""
import numpy as np
import pytest

from optimize.torque_collocation import TorquePointToPoint, effort, solve_by_mesh_continuation

START, TARGET, T = np.deg2rad([0.0, 0.0]), np.deg2rad([20.0, 10.0]), 1.0


@pytest.fixture(scope="module")
def relaxed_p(model):
    from bench.bench_moco import muscles_off
    return muscles_off(model)


def test_mesh_continuation_finds_the_lower_optimum_of_the_same_nlp(model, relaxed_p):
    fine = TorquePointToPoint(model, 20)
    direct = fine.solve(START, TARGET, T, p=relaxed_p)
    cont = solve_by_mesh_continuation(model, 20, START, TARGET, T, coarse_intervals=8, p=relaxed_p)
    assert direct.success and cont.success and cont.coarse_intervals == 8
    assert 0 < cont.coarse_iterations < cont.iterations
    # the same problem: rest to rest between the same poses on the same mesh, scored by the same law
    np.testing.assert_allclose(cont.t, direct.t)
    np.testing.assert_allclose(cont.q[[0, -1]], [START, TARGET], atol=1e-9)
    assert np.abs(cont.qdot[[0, -1]]).max() < 1e-9
    assert cont.cost == pytest.approx(effort(cont.t, cont.tau))
    # the straight line's optimum is a local one: the continuation's is lower
    assert cont.cost < 0.99 * direct.cost
    # and it is an optimum of the fine NLP: started there, Ipopt stays
    again = fine.solve(START, TARGET, T, p=relaxed_p, guess=(cont.q, cont.qdot, cont.tau))
    assert again.success and again.cost == pytest.approx(cont.cost, rel=1e-6)
    assert np.abs(again.q - cont.q).max() < np.deg2rad(1e-3)
