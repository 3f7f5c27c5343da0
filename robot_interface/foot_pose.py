"""The foot pose from what the robot measures: the one definition the assessment and the executor use.

The robot measures its actuator lengths and load-cell forces; its forward kinematics gives the
platform orientation theta assuming a pure rotation about the (nominal or identified) centre of
rotation (thesis 8.4.2). The foot does not move that way: the subtalar axis does not pass through the
robot's centre, so the foot also translates, and the strap between foot and platform twists and
shifts under the wrench it carries. :func:`foot_pose_and_wrench` estimates the joint angles q and the wrench from
the whole measurement model (docstring there); :func:`foot_pose_function` is it as one casadi Function
with the model's ligament tensions at the estimate, which the executor's ligament-tension safety
check uses (robot_interface.executor) and the assessment builds on (robot_interface.assessment
``measurement_function``).
"""
from __future__ import annotations

import casadi as ca


def platform_wrench(platform, dynamics, theta, forces, tau_int):
    """The wrench [F; M about the robot's centre] (G axes) that the platform applies to the foot, from
    the load-cell forces and the interaction moment J^T F - G (about the Euler axes); casadi expressions."""
    from biomech.kinematics import euler_rate_matrix

    _, _, _, Lhat_T, _, _ = platform.f_kinematics(theta, ca.DM(platform.geometry.centre))
    return ca.vertcat(ca.mtimes(Lhat_T.T, forces) + _platform_weight(platform, dynamics),
                      ca.solve(euler_rate_matrix(theta).T, tau_int))


def _platform_weight(platform, dynamics) -> ca.DM:
    """(N, G axes) the weight the foot carries: the end effector and the links' distal masses."""
    p = dynamics.params
    return (p.ee_mass + platform.geometry.n_links * p.link_distal_mass) * ca.DM(p.gravity)


def foot_pose_and_wrench(model, platform, dynamics, theta, forces, tau_int, q0, lengths, centre, gn_steps: int = 3,
                         strap_stiffness: float | None = None, strap_translational_stiffness: float | None = None):
    """(wrench on the foot about the robot's centre (G axes), q), casadi expressions, from the platform
    orientation ``theta`` of the forward kinematics, the load-cell ``forces``, ``tau_int``, a guess
    ``q0``, the measured actuator ``lengths`` and the platform's centre of rotation ``centre`` (robot
    frame; the nominal one or the identified one).

    ``gn_steps`` Gauss-Newton steps on the model's foot kinematics from theta (clipped to the model's
    range), then ``gn_steps`` Gauss-Newton steps on the measured actuator lengths with the whole
    measurement model: the end effector is carried by the foot, whose motion is a rotation R_foot(q)
    AND a translation (the subtalar axis does not pass through the robot's centre: x_E(q) - R_foot(q)
    x_E0, about 1 mm at 15-22 deg inversion), through the strap's deflection under the wrench (rotation
    M_E / ``strap_stiffness``, N m/rad; translation F / ``strap_translational_stiffness``, N/m; about the
    interaction point x_E(q); None: rigid); the actuator lengths are those of that pose
    (``Platform.f_pose_links``: the rotation about ``centre`` plus the translation).

    The wrench is first :func:`platform_wrench` (the links' force lines at the forward-kinematics pose,
    a pure rotation about the centre), then recomputed with the force lines, moment arms and the
    platform's weight (``PlatformDynamics.f_gravity_moment``) at the estimated end-effector pose, and
    the length fit repeated with it (``tau_int`` enters only the first wrench). At the range ends the translation
    moves the force lines enough to shift the subtalar moment by 0.01-0.09 N m."""
    from biomech.kinematics import FootKinematics, euler_xyz_from_R, rot_axis_angle

    n = platform.geometry.n_links
    fk = FootKinematics.from_model(model).f
    q = q0
    for _ in range(gn_steps):
        e, J = fk(q)
        q = q + ca.solve(ca.mtimes(J.T, J) + 1e-9 * ca.SX.eye(2), ca.mtimes(J.T, theta - e))
    q = ca.fmin(ca.fmax(q, ca.DM(model.q_lower)), ca.DM(model.q_upper))

    qs, ws, cs = ca.SX.sym("q", 2), ca.SX.sym("w", 6), ca.SX.sym("c", 3)
    ls, Fs = ca.SX.sym("lengths", n), ca.SX.sym("F", n)
    x_E, R_foot = model.f_interaction_point(qs), model.f_foot_rotation(qs)
    t_foot = x_E - ca.mtimes(R_foot, ca.DM(model.x_E0))            # the foot's translation (G)
    F_foot, M_E = ws[0:3], ws[3:6] + ca.cross(-x_E, ws[0:3])        # the wrench about x_E(q)
    R_strap, d_strap = ca.SX.eye(3), ca.SX.zeros(3)
    if strap_stiffness is not None:                                 # strap twist (rotation vector), EE - foot
        phi = M_E / float(strap_stiffness)
        angle = ca.sqrt(ca.sumsqr(phi) + 1e-30)
        R_strap = rot_axis_angle(phi / angle, angle)
    if strap_translational_stiffness is not None:
        d_strap = F_foot / float(strap_translational_stiffness)
    # EE point p -> x_E + d + R_strap (R_foot p + t_foot - x_E) = R_ee p + t_ee (G, origin at the centre)
    R_ee = ca.mtimes(R_strap, R_foot)
    t_ee = x_E + d_strap + ca.mtimes(R_strap, t_foot - x_E)
    l_pose, Lhat_T, r_T = platform.f_pose_links(euler_xyz_from_R(R_ee), cs, t_ee)
    r = l_pose - ls
    f_r = ca.Function("length_residual", [qs, ws, ls, cs], [r, ca.jacobian(r, qs)])

    def fit(q, w):
        for _ in range(gn_steps):
            r_k, J_k = f_r(q, w, lengths, centre)
            q = q - ca.solve(ca.mtimes(J_k.T, J_k) + 1e-12 * ca.SX.eye(2), ca.mtimes(J_k.T, r_k))
        return ca.fmin(ca.fmax(q, ca.DM(model.q_lower)), ca.DM(model.q_upper))

    # the wrench with the links' force lines and the platform's weight at the estimated pose
    weight = _platform_weight(platform, dynamics)
    f_links = ca.mtimes(Lhat_T.T, Fs)
    m_links = sum(ca.cross(r_T[i, :].T, Lhat_T[i, :].T * Fs[i]) for i in range(n))
    m_weight = dynamics.f_gravity_moment(euler_xyz_from_R(R_ee)) + ca.cross(t_ee, weight)
    f_wrench_at_pose = ca.Function("wrench_at_pose", [qs, ws, cs, Fs],
                                   [ca.vertcat(f_links + weight, m_links + m_weight)])
    w_fk = platform_wrench(platform, dynamics, theta, forces, tau_int)
    q = fit(q, w_fk)
    w = f_wrench_at_pose(q, w_fk, centre, forces)
    return w, fit(q, w)


def foot_pose_function(model, platform, dynamics, gn_steps: int = 3, strap_stiffness: float | None = None,
                       strap_translational_stiffness: float | None = None) -> ca.Function:
    """(theta, load-cell forces, tau_int, q guess, actuator lengths, centre) -> (wrench on the foot
    about the centre at the estimated pose, q of :func:`foot_pose_and_wrench`, the model's ligament tensions at q with its
    nominal parameters, f_static)."""
    n = platform.geometry.n_links
    th, F, tau, q0 = ca.SX.sym("theta", 3), ca.SX.sym("F", n), ca.SX.sym("tau", 3), ca.SX.sym("q0", 2)
    lengths, centre = ca.SX.sym("lengths", n), ca.SX.sym("centre", 3)
    w, q = foot_pose_and_wrench(model, platform, dynamics, th, F, tau, q0, lengths, centre, gn_steps,
                                strap_stiffness, strap_translational_stiffness)
    t_lig = model.f_static(q, ca.DM(model.p_nominal))[0]
    return ca.Function("foot_pose", [th, F, tau, q0, lengths, centre], [w, q, t_lig],
                       ["theta", "F", "tau_int", "q_guess", "lengths", "centre"], ["wrench", "q", "t_lig"])


class LigamentTensionObserver:
    """The executor's ligament-tension estimate, every control period: q from
    :func:`foot_pose_function` (the measured lengths and wrench, the strap, the centre in use), then
    the model's ligament tensions along that estimated motion WITH their viscoelastic state (thesis
    (5.4)-(5.6), the model's ``f_rhs_passive``): delta2' = L' - f2(delta2)/c2 integrated over the
    period along the estimated q (biomech.relaxation.ligament_state_step), starting relaxed
    (delta2 = 0: the steady state f_static the foot rests in before the motion). The steady-state tension alone misses the serial
    spring's share while a ligament is being stretched: up to ~15 N in a 20 deg plantarflexion at
    20 deg/s on the simulated robot, 100 times the error of the pose estimate itself."""

    def __init__(self, model, platform, dynamics, period: float, strap_stiffness: float | None = None,
                 strap_translational_stiffness: float | None = None):
        import numpy as np

        self.model, self.period = model, float(period)
        from biomech.relaxation import ligament_state_step

        self.f_pose = foot_pose_function(model, platform, dynamics, strap_stiffness=strap_stiffness,
                                         strap_translational_stiffness=strap_translational_stiffness)
        n = model.n_lig
        q, q_prev, d2, h = ca.SX.sym("q", 2), ca.SX.sym("q_prev", 2), ca.SX.sym("delta2", n), ca.SX.sym("h")
        d2_new, t_lig, _ = ligament_state_step(model)(q_prev, q, d2, h, ca.DM(model.p_nominal))
        self.f_step = ca.Function("ligament_observer_step", [q, q_prev, d2, h], [t_lig, d2_new])
        self.q = None
        self.delta2 = np.zeros(n)

    def update(self, theta, forces, tau_int, lengths, centre, q_guess):
        """(q, ligament tensions) at this period's measurements; None, None if they are not finite."""
        import numpy as np

        args = [np.asarray(v, float).ravel() for v in (theta, forces, tau_int, lengths, centre)]
        if not all(np.all(np.isfinite(a)) for a in args):
            return None, None
        guess = np.asarray(q_guess, float) if self.q is None else self.q
        _, q, _ = self.f_pose(args[0], args[1], args[2], guess, args[3], args[4])
        q = np.asarray(q, float).ravel()
        t_lig, d2 = self.f_step(q, q if self.q is None else self.q, self.delta2, self.period)
        self.q, self.delta2 = q, np.asarray(d2, float).ravel()
        return q, np.asarray(t_lig, float).ravel()
