"""The Moco race (bench/bench_moco.py) states the same problem on both sides: at a small mesh, Moco's
MocoCasADiSolver on the exported model and ours (optimize.torque_collocation) reach the same optimum,
scored by the same law (J = trapz(|tau|^2)). Moco runs in a child process."""
import numpy as np
import pytest

from biomech import opensim_export as E

pytestmark = pytest.mark.skipif(not E.opensim_available(),
                                reason="opensim is not importable (optional: pip install opensim)")


def test_moco_and_ours_solve_the_same_problem(tmp_path):
    from bench.bench_moco import race

    r = race(n_intervals=8, osim_dir=tmp_path)
    ours, moco = r["ours"], r["moco"]
    assert ours.success and moco["success"]
    assert r["J_moco"] == pytest.approx(r["J_ours"], rel=0.02)
    # Moco's own objective is the same integral
    assert moco["objective"] == pytest.approx(r["J_moco"], rel=1e-6)
    # and the same motion: start, target, rest at both ends, the path between them
    np.testing.assert_allclose(moco["t"], ours.t, atol=1e-12)
    np.testing.assert_allclose(moco["q"], ours.q, atol=np.deg2rad(0.2))
    np.testing.assert_allclose(moco["q"][-1], np.deg2rad([20.0, 10.0]), atol=1e-9)
    assert np.abs(moco["qdot"][[0, -1]]).max() < 1e-9
