"""Thesis 6.3.2 / Table 6.3 on the default model (qualitative: the thesis's parameter files are
lost, so only the shape of the result is a target: a clearly lower cost, a path that leaves the
straight line, the end subtalar angle lowered; spec ch5/6 §8.4)."""
import math

import numpy as np
import pytest

from optimize import spline
from optimize import spline_problem as SP


@pytest.fixture(scope="module")
def result():
    from biomech.model import build_default_model
    return SP.SplinePathProblem(build_default_model()).solve()


def test_table63_converges_with_a_clearly_lower_cost(result):
    assert result.success, result.status
    assert result.ratio < 0.95  # thesis: 0.788


def test_table63_path_leaves_the_straight_line(result):
    pts = spline.KeypointSpline(result.keypoints).evaluate(np.linspace(0, 1, 201))
    d = np.asarray(SP.TABLE_6_3_END) / np.linalg.norm(SP.TABLE_6_3_END)
    off = np.abs(pts[:, 0] * d[1] - pts[:, 1] * d[0])  # distance from the chord
    assert np.max(off) > math.radians(2)


def test_table63_end_subtalar_angle_lowered_within_5_deg(result):
    end_s = result.end_rad[1]
    assert SP.TABLE_6_3_END[1] - math.radians(5) - 1e-7 <= end_s < SP.TABLE_6_3_END[1] - math.radians(0.5)
    assert result.end_rad[0] == pytest.approx(SP.TABLE_6_3_END[0])


def test_initial_cost_by_the_thesis_rule_and_length(result):
    assert spline.KeypointSpline(result.keypoints_initial).length() == pytest.approx(0.8233, abs=5e-5)
    assert result.cost_initial > 0


@pytest.fixture(scope="module")
def problems():
    from biomech.model import build_default_model
    model = build_default_model()
    return SP.SplinePathProblem(model), SP.SplinePathProblem(model, SP.SplineSettings(ligament_smoothing=0.0))


@pytest.mark.parametrize("end_deg", [(-20.0, 10.0), (-25.0, -20.0)])
def test_targets_where_the_exact_law_kink_stalls_ipopt_converge_with_smoothing(problems, end_deg):
    """With the exact ligament law these targets run into Ipopt's iteration limit (the cost has a
    kink where a ligament goes slack); the default smooth switch in the NLP converges, and the
    optimum it finds is at least as good under the exact law as the exact-law run's last iterate."""
    smooth, exact = problems
    end = np.radians(end_deg)
    r = smooth.solve(end=end)
    assert r.success, r.status
    par = smooth.parameters((0.0, 0.0), end, SP.TABLE_6_3_WEIGHTS)
    z = smooth.decision_from_keypoints(r.keypoints)
    # the reported cost is the exact law's; the NLP's own objective differs only by the smoothing
    assert r.cost_final == pytest.approx(float(exact.f_cost(z, par)), rel=1e-12)
    assert r.stats["cost_nlp"] == pytest.approx(r.cost_final, rel=2e-3)
    r_exact = exact.solve(end=end)  # Maximum_Iterations_Exceeded on the current data
    assert r.cost_final <= r_exact.cost_final * (1 + 1e-4)


def test_smoothing_zero_is_the_exact_law(problems):
    _, exact = problems
    assert exact.nlp_model is exact.model
    r = exact.solve()
    assert r.success and r.stats["ligament_smoothing"] == 0.0 and r.stats["cost_nlp"] == r.cost_final


def test_negative_smoothing_is_refused():
    with pytest.raises(SP.AnkleRehabError, match="ligament_smoothing"):
        SP.SplineSettings(ligament_smoothing=-1e-3)
