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
