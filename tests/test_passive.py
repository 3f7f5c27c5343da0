"""Thesis Sec. 6.1.1 / Fig 6.1 passive moment-angle features and the Fig 6.8/6.9 holding-wrench
pattern on the default model, gravity off (spec ch5_ch6 sections 6.1, 6.4).

Angles are the foot's XYZ Euler angles (X flexion, Y inversion), i.e. measured from the neutral
orientation, as the ramp of ``biomech.simulate.passive_ramp``; ``excursion`` is the change from the rest
pose (the passive equilibrium at zero moment), ``reach`` the angle from neutral. The thesis states the
range features relative to the neutral orientation ("small moments ... around the neutral foot
orientation ... increased more rapidly as the foot moved further away from its neutral position"), as
do its Table 3.1 ranges of motion and the Riener & Edrich 1999 curve it compares with (Fig 6.2).
"""
import numpy as np
import pytest

from biomech.model import build_default_model
from biomech.simulate import passive_ramp


@pytest.fixture(scope="module")
def model():
    return build_default_model(gravity_G=(0, 0, 0))


@pytest.fixture(scope="module")
def ramps(model):
    return {d: passive_ramp(model, d, peak_moment=20, rate=2.0) for d in ("flexion", "inversion")}


def angle(r, M):
    m, a = r["moment_Nm"], np.rad2deg(r["angle_rad"])
    assert m.min() <= M <= m.max(), f"ramp did not reach {M} N m (left the model range)"
    return float(np.interp(M, m, a))


def excursion(r, M):
    """Angle change from the rest pose (moment 0) to moment M, positive in the sense of M."""
    return np.sign(M) * (angle(r, M) - angle(r, 0.0))


def reach(r, M):
    """Angle from the neutral orientation reached at moment M, positive in the sense of M."""
    return np.sign(M) * angle(r, M)


def stiffness(r, M, h=1.0):
    return 2 * h / (angle(r, M + h) - angle(r, M - h))   # N m / deg


def test_dorsiflexion_stiffer_with_smaller_range(ramps):
    r = ramps["flexion"]
    assert excursion(r, -10) < excursion(r, 10)
    assert reach(r, -10) < reach(r, 10)
    assert stiffness(r, -5) > stiffness(r, 5)


@pytest.mark.parametrize("M", [5.0, 10.0])
def test_inversion_range_larger_than_eversion(ramps, M):
    r = ramps["inversion"]
    assert reach(r, M) > reach(r, -M)


@pytest.mark.xfail(strict=True, reason=(
    "not a thesis statement but a known weakness: from the relaxed rest pose (about 6 deg inverted, held "
    "there by the passive tibialis posterior) eversion goes further than inversion (20 vs 12 deg at 10 N m). "
    "The eversion end has one taut restraint (TaNL) where the inversion end has three (CFL, LTaCL, ATCL): "
    "the superficial deltoid lengthens more in plantarflexion than in eversion on these meshes (TiCL nearly "
    "parallel to the subtalar axis, 7 mm eversion arm), so the range-end rest-length rule makes it taut in "
    "plantarflexion; and the model, like the thesis's, has no bony talocalcaneal contact"))
def test_inversion_excursion_from_rest_larger_than_eversion(ramps):
    r = ramps["inversion"]
    assert excursion(r, 10) > excursion(r, -10)


@pytest.mark.parametrize("direction", ["flexion", "inversion"])
def test_small_moments_near_neutral(ramps, direction):
    r = ramps[direction]
    assert angle(r, 1.0) - angle(r, -1.0) > 3.0    # several degrees between -1 and +1 N m


@pytest.mark.parametrize("direction", ["flexion", "inversion"])
def test_exponential_stiffening(ramps, direction):
    r = ramps[direction]
    k0 = stiffness(r, 0.0)
    for M in (-10.0, 10.0):
        assert stiffness(r, M) > 3.0 * k0, f"{direction}: stiffness at {M} N m not several times that near 0"


def test_holding_wrench_pattern(model):
    """Fig 6.8/6.9: supinated (30, 20) deg needs a small holding moment (thesis |M| 1.7 N m), pronated
    (-30, -20) deg a far larger one (thesis ~34 N m) dominated by the soleus."""
    def moment(q_deg):
        w = model.static(np.deg2rad(q_deg))["wrench"]
        return np.linalg.norm([w["Mx"], w["My"], w["Mz"]])
    sup, pro = moment([30, 20]), moment([-30, -20])
    assert sup < 6.0
    assert pro > 20.0 and pro > 4.0 * sup
    f = model.static(np.deg2rad([-30, -20]))["muscle_force_N"]
    assert max(f, key=f.get) == "SOL"
