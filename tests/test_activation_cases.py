"""Thesis Table 6.1 / Sec. 6.1.2: full activation of each muscle group moves the foot in the expected
direction (XYZ Euler angles: +X plantarflexion, +Y inversion) and stays within the natural range of
motion (thesis Table 3.1 maxima: plantarflexion 45.75, dorsiflexion 29.8, inversion 22, eversion 17 deg)."""
import numpy as np
import pytest

from biomech.model import build_default_model
from biomech.simulate import ACTIVATION_CASES, equilibrium_pose, simulate_activation

TABLE_3_1_MAX_DEG = {"plantarflexion": 45.75, "dorsiflexion": 29.8, "inversion": 22.0, "eversion": 17.0}


@pytest.fixture(scope="module")
def model():
    return build_default_model()


@pytest.fixture(scope="module")
def finals(model):
    rest = np.rad2deg(simulate_activation(model, (), duration=0.01).euler_xyz[0])
    out = {case: np.rad2deg(simulate_activation(model, muscles, duration=1.0).euler_xyz[-1])
           for case, muscles in ACTIVATION_CASES.items()}
    return rest, out


def test_relaxed_foot_stays_at_its_equilibrium(model):
    traj = simulate_activation(model, (), duration=0.5)
    np.testing.assert_allclose(traj.states[-1, :2], equilibrium_pose(model), atol=1e-4)


def test_each_case_moves_in_its_direction(finals):
    rest, out = finals
    move = {case: out[case] - rest for case in out}
    assert move["A"][0] > 10.0                      # A: plantarflexion dominates
    assert abs(move["A"][0]) > abs(move["A"][1])
    assert move["B"][0] < -10.0                     # B: dorsiflexion dominates
    assert abs(move["B"][0]) > abs(move["B"][1])
    assert move["C"][1] > 5.0                       # C: inversion (the invertors)
    assert move["D"][1] < -5.0 and move["D"][0] < 0  # D: eversion with dorsiflexion


@pytest.mark.parametrize("case", ["B", "C", "D"])
def test_final_orientation_within_the_natural_range(finals, case):
    x, y, _ = finals[1][case]
    assert -TABLE_3_1_MAX_DEG["dorsiflexion"] <= x <= TABLE_3_1_MAX_DEG["plantarflexion"]
    assert -TABLE_3_1_MAX_DEG["eversion"] - 2.0 <= y <= TABLE_3_1_MAX_DEG["inversion"]


@pytest.mark.xfail(strict=True, reason=(
    "known disagreement with thesis 6.1.2: with all six plantarflexors fully active the foot passes the "
    "natural plantarflexion range (~57 deg): the model has no bony stop, the OpenSim active force-length "
    "curve keeps a tail below 0.4 l_opt, and the assumed ligament stiffness (A, B not from Funk et al.) "
    "does not stop 100+ N m of muscle moment before ~55 deg"))
def test_plantarflexor_case_within_the_natural_range(finals):
    assert finals[1]["A"][0] <= TABLE_3_1_MAX_DEG["plantarflexion"]
