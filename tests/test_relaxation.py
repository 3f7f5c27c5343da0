"""The ligaments' viscoelastic state along a recorded motion (biomech.relaxation) against the
independent Exudyn foot, which integrates the same state equation inside its own multibody solver;
and the calibration's use of it (optimize.calibration.PoseHistory)."""
from __future__ import annotations

import numpy as np
import pytest

from biomech import exudyn_model as em
from biomech import simulate
from biomech.relaxation import resample_history, state_history


@pytest.fixture(scope="module")
def stretch_and_hold(model):
    """The Exudyn foot pushed into inversion by a moment ramp (0.4 s) and held there (0.8 s)."""
    q_rest = simulate.equilibrium_pose(model)
    axis = np.array([0.0, 1.0, 0.0])                      # about G's y axis: inversion of the right foot

    def wrench(t):
        return np.r_[0.0, 0.0, 0.0, 6.0 * min(t / 0.4, 1.0) * axis]

    foot = em.ExudynFoot(model, q0=q_rest, graphics=False, user_functions="symbolic", wrench_function=wrench)
    return em.simulate_foot(foot, 1.2, step=1e-3, sample_period=3e-3)


def test_state_along_the_exudyn_motion_gives_its_tensions(model, stretch_and_hold):
    run = stretch_and_hold
    n = model.n_lig
    _, t_lig, Q = state_history(model, run.time, run.q)
    t_lig = np.asarray(t_lig).T
    exudyn = run.tensions[:, :n]
    static = np.array([np.asarray(model.f_static(q, model.p_nominal)[0]).ravel() for q in run.q])
    moved = np.degrees(np.ptp(run.q, axis=0)).max()
    assert moved > 5.0                                     # it really moved
    # the state matters: during the stretch the tissue carries more than its steady state ...
    assert np.max(np.abs(exudyn - static)) > 1.0
    # ... and the history reproduces Exudyn's tensions
    assert np.max(np.abs(t_lig - exudyn)) < 0.05 * max(1.0, np.max(np.abs(exudyn - static)))
    # relaxation during the hold: the excess over the steady state decays
    hold = run.time > 0.5
    excess = np.abs(exudyn - static)[hold].max(axis=1)
    assert excess[-1] < 0.7 * excess[0]


def test_resampled_history_stays_close(model):
    """An assessment-like step (cosine ramp to 20 deg inversion in 0.5 s, 1.2 s hold) recorded at the
    robot's 3 ms: 15 ms blocks (the calibration's) give the tensions of the full-rate integration."""
    t = np.arange(0.0, 1.7, 0.003)
    s = np.where(t < 0.5, 0.5 - 0.5 * np.cos(np.pi * t / 0.5), 1.0)
    q = np.radians(20.0) * s[:, None] * np.array([[0.0, 1.0]])
    _, t_full, Q_full = state_history(model, t, q)
    t_b, q_b, block = resample_history(t, q, 0.015)
    assert t_b.size < t.size / 4 and block.max() == t_b.size - 1
    _, t_res, Q_res = state_history(model, t_b, q_b)
    t_full = np.asarray(t_full)
    assert t_full.max() > 20.0                                              # loaded ligaments
    settled = t > 1.7 - 0.3 * 1.2                                            # what a hold's sample averages
    # within 0.5 % of the largest tension, and 0.01 N m (a tenth of the calibration's moment sigma)
    assert np.max(np.abs(np.asarray(t_res)[:, block][:, settled] - t_full[:, settled])) < 0.005 * t_full.max()
    assert np.max(np.abs(np.asarray(Q_res)[:, block][:, settled] - np.asarray(Q_full)[:, settled])) < 0.01


def test_held_pose_relaxes_toward_the_steady_state(model):
    """Held at one pose, the moment approaches f_static's (same physics, no second copy); slowly,
    because at small strains the serial spring is soft and its time constant longer than the ~1 s
    fixed at 5 % strain (biomech.ligament.c2_from_relaxation_time)."""
    q = np.radians([[0.0, 0.0]] * 5 + [[5.0, 12.0]] * 400)
    t = np.arange(len(q)) * 0.02
    _, _, Q = state_history(model, t, q)
    Q_static = np.asarray(model.f_static(q[-1], model.p_nominal)[2]).ravel()
    gap = np.abs(np.asarray(Q)[:, 5:] - Q_static[:, None]).max(axis=0)
    assert gap[1] > 0.05 and gap[-1] < 0.01
    assert np.all(np.diff(gap[1:]) <= 1e-9)                                  # monotone relaxation
