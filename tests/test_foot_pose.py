"""The foot pose and the wrench on the foot from what the robot measures (robot_interface.foot_pose),
against the platform's geometry written out in numpy: the foot rotates AND translates (its subtalar
axis misses the robot's centre), so the end effector's points are c + R_foot (P - c) + t_foot."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from biomech.kinematics import euler_xyz_from_R_np
from robot_interface.foot_pose import foot_pose_function, platform_wrench
from robot_interface.platform_dynamics import PlatformDynamics

FORCES_N = np.array([30.0, -20.0, 25.0, 10.0])


@pytest.fixture(scope="module")
def dynamics(platform):
    return PlatformDynamics(platform, platform.data.dynamics)


def test_pose_links_are_the_platform_lengths_plus_a_translation(platform):
    g = platform.geometry
    theta, t = np.radians([4.0, -9.0, 2.0]), np.array([0.003, -0.002, 0.001])
    l0 = np.asarray(platform.f_pose_links(theta, g.centre, np.zeros(3))[0]).ravel()
    np.testing.assert_allclose(l0, platform.lengths(theta), atol=1e-15)
    l, L_hat, r = (np.asarray(v) for v in platform.f_pose_links(np.zeros(3), g.centre, t))
    d = g.platform_points + t - g.base_points            # at theta = 0 the points are P + t
    np.testing.assert_allclose(l.ravel(), np.linalg.norm(d, axis=1), atol=1e-15)
    np.testing.assert_allclose(L_hat, d / np.linalg.norm(d, axis=1)[:, None], atol=1e-15)
    np.testing.assert_allclose(r, g.platform_points + t - g.centre, atol=1e-15)


def _measured(model, platform, dynamics, q):
    """What a rigidly strapped robot measures with the foot at q and the load cells at FORCES_N,
    and the true wrench on the foot about the centre, from the geometry in numpy."""
    g = platform.geometry
    c = np.asarray(g.centre, float)
    R_foot = np.asarray(model.f_foot_rotation(q))
    t_foot = np.asarray(model.f_interaction_point(q)).ravel() - R_foot @ model.x_E0
    P = c + (g.platform_points - c) @ R_foot.T + t_foot
    d = P - g.base_points
    lengths = np.linalg.norm(d, axis=1)
    L_hat = d / lengths[:, None]
    theta = platform.forward_kinematics(lengths, residual_tol=1e-3)    # no pure rotation fits exactly
    tau_int = platform.jacobian(theta).T @ FORCES_N - dynamics.gravity(theta)
    p = dynamics.params
    weight = (p.ee_mass + g.n_links * p.link_distal_mass) * np.asarray(p.gravity, float)
    gravity_moment = np.asarray(dynamics.f_gravity_moment(euler_xyz_from_R_np(R_foot))).ravel()
    force = L_hat.T @ FORCES_N + weight
    moment = np.cross(P - c, L_hat * FORCES_N[:, None]).sum(axis=0) + gravity_moment + np.cross(t_foot, weight)
    return theta, tau_int, lengths, np.r_[force, moment]


@pytest.mark.parametrize("q_deg", [(0.0, 18.0), (15.0, -8.0), (-12.0, 10.0), (20.0, 0.0)])
def test_pose_and_wrench_of_a_translated_foot_are_recovered(model, platform, dynamics, q_deg):
    q = np.radians(q_deg)
    theta, tau_int, lengths, w_true = _measured(model, platform, dynamics, q)
    f = foot_pose_function(model, platform, dynamics)
    w, q_est, _ = (np.asarray(v).ravel() for v in f(theta, FORCES_N, tau_int, np.zeros(2), lengths,
                                                   platform.geometry.centre))
    np.testing.assert_allclose(q_est, q, atol=1e-7)
    np.testing.assert_allclose(w, w_true, atol=1e-7)
    # the wrench at the forward-kinematics pose (a pure rotation about the centre) is further off
    w_fk = np.asarray(platform_wrench(platform, dynamics, ca.DM(theta), ca.DM(FORCES_N), ca.DM(tau_int))).ravel()
    assert np.max(np.abs(w_fk[3:] - w_true[3:])) > 3 * np.max(np.abs(w[3:] - w_true[3:]))
