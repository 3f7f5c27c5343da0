"""Tests for biomech.kinematics: conventions, the biaxial chain, its inverse and the extended model."""

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from anklecore.errors import AnkleRehabError, ModelRangeError
from biomech import kinematics as kin
from biomech.kinematics import (
    TILTS_TABLE_4_1,
    TILTS_TABLE_4_3,
    BiaxialAxes,
    ExtendedBiaxialAxes,
)

DEG = np.pi / 180
RNG = np.random.default_rng(20240611)

# Table 4.1 XYZ grid: X [-30, 45], Y [-25, 25], Z [-30, 30] deg at 5 deg (16 x 11 x 13 = 2288).
GRID_XYZ = np.array(
    np.meshgrid(np.arange(-30, 46, 5), np.arange(-25, 26, 5), np.arange(-30, 31, 5), indexing="ij")
).reshape(3, -1).T * DEG

# Plausible (not thesis) joint centres in G: subtalar centre posterior-inferior of the ankle centre.
X_A = np.array([0.0, 0.0, 0.0])
X_S = np.array([-0.008, -0.049, 0.042])


@pytest.fixture(scope="module")
def axes():
    return BiaxialAxes.from_tilts(TILTS_TABLE_4_3, X_A, X_S)


def random_q(n):
    return np.column_stack([RNG.uniform(-0.8, 0.8, n), RNG.uniform(-0.6, 0.6, n)])


# --------------------------------------------------------------------------------- Euler angles

def test_zxy_matrix_is_the_printed_4_17():
    x, y, z = 0.3, -0.2, 0.45
    Cx, Sx, Cy, Sy, Cz, Sz = np.cos(x), np.sin(x), np.cos(y), np.sin(y), np.cos(z), np.sin(z)
    printed = np.array([
        [Cz * Cy - Sz * Sx * Sy, -Sz * Cx, Cz * Sy + Sz * Sx * Cy],
        [Sz * Cy + Cz * Sx * Sy, Cz * Cx, Sz * Sy - Cz * Sx * Cy],
        [-Cx * Sy, Sx, Cx * Cy],
    ])
    np.testing.assert_allclose(kin.R_from_euler_zxy_np([x, y, z]), printed, atol=1e-15)


def test_euler_conventions_match_scipy_intrinsic_sequences():
    a = RNG.uniform(-1.2, 1.2, (50, 3))
    np.testing.assert_allclose(kin.R_from_euler_xyz_np(a), Rotation.from_euler("XYZ", a).as_matrix(), atol=1e-14)
    zxy = Rotation.from_euler("ZXY", a[:, [2, 0, 1]]).as_matrix()  # thesis order [x, y, z]
    np.testing.assert_allclose(kin.R_from_euler_zxy_np(a), zxy, atol=1e-14)


@pytest.mark.parametrize("convention", ["xyz", "zxy"])
def test_euler_round_trip_over_table_4_1_ranges(convention):
    to_R = getattr(kin, f"R_from_euler_{convention}_np")
    from_R = getattr(kin, f"euler_{convention}_from_R_np")
    back = from_R(to_R(GRID_XYZ))
    assert back.shape == GRID_XYZ.shape
    assert np.abs(back - GRID_XYZ).max() < 1e-12
    # matrix -> angles -> matrix over random rotations of the same magnitude
    R = Rotation.from_rotvec(RNG.uniform(-0.7, 0.7, (200, 3))).as_matrix()
    assert np.abs(to_R(from_R(R)) - R).max() < 1e-12


def test_zxy_to_xyz_same_orientation():
    a = RNG.uniform(-0.5, 0.5, 3)
    np.testing.assert_allclose(kin.R_from_euler_xyz_np(kin.zxy_to_xyz_np(a)), kin.R_from_euler_zxy_np(a), atol=1e-14)


def test_xyz_gimbal_lock_raises_clear_error():
    R = kin.R_from_euler_xyz_np([0.2, np.pi / 2, 0.1])
    with pytest.raises(ModelRangeError, match=r"gimbal lock, Y = 90\.0"):
        kin.euler_xyz_from_R_np(R)
    # still fine at 89.9 deg, and exact
    a = np.array([0.2, 89.9 * DEG, 0.1])
    np.testing.assert_allclose(kin.euler_xyz_from_R_np(kin.R_from_euler_xyz_np(a)), a, atol=1e-10)


def test_euler_bad_input():
    with pytest.raises(AnkleRehabError, match="shape"):
        kin.R_from_euler_xyz_np([0.1, 0.2])
    with pytest.raises(AnkleRehabError, match="finite"):
        kin.R_from_euler_xyz_np([0.1, np.nan, 0.0])
    with pytest.raises(AnkleRehabError, match="not a proper rotation"):
        kin.euler_xyz_from_R_np(np.diag([1.0, 1.0, 2.0]))


def test_expressions_accept_sx_and_mx():
    for sym in (ca.SX, ca.MX):
        a = sym.sym("a", 3)
        f = ca.Function("f", [a], [kin.euler_xyz_from_R(kin.R_from_euler_xyz(a))])
        np.testing.assert_allclose(np.array(f([0.1, -0.2, 0.3])).ravel(), [0.1, -0.2, 0.3], atol=1e-15)


# --------------------------------------------------------------------------------- the chain

def test_tilts_give_the_spec_axes_and_round_trip(axes):
    np.testing.assert_allclose(axes.axis_ankle_G, [0.9944, 0.1045, -0.0185], atol=1e-4)
    np.testing.assert_allclose(axes.axis_subtalar_G, [0.3051, 0.7187, -0.6248], atol=1e-4)
    np.testing.assert_allclose(axes.tilts(), TILTS_TABLE_4_3, atol=1e-14)
    # global-reference re-expression of the same subtalar axis (spec ch4 section 1.7 / 8.1)
    np.testing.assert_allclose(axes.tilts("global")[2:], [1.16938, 0.67487], atol=1e-5)
    same = BiaxialAxes.from_tilts(axes.tilts("global"), subtalar_reference="global")
    np.testing.assert_allclose(same.axis_subtalar_G, axes.axis_subtalar_G, atol=1e-14)


def test_foot_rotation_against_scipy_rotation_vectors(axes):
    for q in random_q(30):
        R_ref = (Rotation.from_rotvec(axes.axis_ankle_G * q[0]) * Rotation.from_rotvec(axes.axis_subtalar_G * q[1])).as_matrix()
        np.testing.assert_allclose(axes.foot_rotation_np(q), R_ref, atol=1e-14)
        np.testing.assert_allclose(np.array(axes.f_R_G_talus(q)), Rotation.from_rotvec(axes.axis_ankle_G * q[0]).as_matrix(), atol=1e-14)


def test_points_against_scipy_chain(axes):
    p_G0 = np.array([0.01, 0.16, 0.06])  # a toe point
    for q in random_q(10):
        Ra = Rotation.from_rotvec(axes.axis_ankle_G * q[0])
        Rs = Rotation.from_rotvec(axes.axis_subtalar_G * q[1])
        x_S_now = X_A + Ra.apply(X_S - X_A)
        # subtalar rotation about the *moved* subtalar line, after the ankle rotation
        p_ref = x_S_now + (Ra * Rs * Ra.inv()).apply(X_A + Ra.apply(p_G0 - X_A) - x_S_now)
        np.testing.assert_allclose(np.array(axes.f_point_foot(q, p_G0)).ravel(), p_ref, atol=1e-15)
        np.testing.assert_allclose(np.array(axes.f_point_talus(q, X_S)).ravel(), x_S_now, atol=1e-15)
        T = np.array(axes.T_G_foot(q))
        np.testing.assert_allclose(T[:3, :3] @ p_G0 + T[:3, 3], p_ref, atol=1e-15)


def test_4_8_equals_4_7_and_axis_form():
    rho = np.array([0.2, -0.1, 0.9, 0.5])
    t_0a, t_as, t_0f = np.array([0.01, -0.02, 0.005]), np.array([-0.01, -0.045, 0.04]), np.array([0.0, 0.05, 0.03])
    axes = BiaxialAxes.from_tilts(rho, t_0a, t_0a + np.array(kin.frames_from_tilts(rho)[0]) @ t_as)
    for q in random_q(20):
        R48 = np.array(kin.R_G_foot_from_tilts(rho, q))
        T47 = np.array(kin.T_G_foot_from_tilts(rho, t_0a, t_as, t_0f, q))
        np.testing.assert_allclose(T47[:3, :3], R48, atol=1e-14)
        np.testing.assert_allclose(axes.foot_rotation_np(q), R48, atol=1e-14)
        # (4.7) moves the foot-frame origin like any foot point with neutral position t_0f
        np.testing.assert_allclose(T47[:3, 3], np.array(axes.f_point_foot(q, t_0f)).ravel(), atol=1e-15)
    np.testing.assert_allclose(np.array(kin.T_G_foot_from_tilts(rho, t_0a, t_as, t_0f, [0, 0]))[:3, 3], t_0f, atol=1e-16)


def test_printed_5_36_is_a_typo():
    """Printed: R_0a Rx_a R_as^T R_0s Rx_s R_0s^T. It differs from (4.7) and does not even give the
    neutral pose at q = 0 (it gives R_as^T), hence the corrected form is implemented."""
    rho = np.array(TILTS_TABLE_4_3)
    R_0a, R_0s = (np.array(R) for R in kin.frames_from_tilts(rho))
    R_as = R_0a.T @ R_0s

    def printed(q):
        return R_0a @ np.array(kin.rot_x(q[0])) @ R_as.T @ R_0s @ np.array(kin.rot_x(q[1])) @ R_0s.T

    q = np.array([0.3, 0.2])
    assert np.abs(printed(q) - np.array(kin.R_G_foot_from_tilts(rho, q))).max() > 0.1
    assert np.abs(printed([0.0, 0.0]) - np.eye(3)).max() > 0.1


def test_angular_velocity_jacobian_matches_finite_differences(axes):
    h = 1e-6
    for q in random_q(10):
        qd = RNG.normal(size=2)
        R_dot = (axes.foot_rotation_np(q + h * qd) - axes.foot_rotation_np(q - h * qd)) / (2 * h)
        W = R_dot @ axes.foot_rotation_np(q).T
        omega_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
        omega = np.array(axes.f_angular_velocity_jacobian(q)) @ qd
        np.testing.assert_allclose(omega, omega_fd, atol=1e-8)


def test_point_derivatives_are_axis_cross_products(axes):
    q = ca.SX.sym("q", 2)
    p = np.array([0.03, 0.12, 0.07])
    x = axes.transform_point_foot(q, p)
    f = ca.Function("f", [q], [ca.jacobian(x, q), x, axes.v_s(q), axes.transform_point_talus(q, X_S)])
    for qn in random_q(10):
        J, xn, v_s, x_S = (np.array(v) for v in f(qn))
        np.testing.assert_allclose(J[:, 0], np.cross(axes.axis_ankle_G, xn.ravel() - X_A), atol=1e-15)
        np.testing.assert_allclose(J[:, 1], np.cross(v_s.ravel(), xn.ravel() - x_S.ravel()), atol=1e-15)


def test_sign_conventions_plantarflexion_and_inversion(axes):
    toe_G0 = np.array([0.0, 0.18, 0.06])   # anterior, below the ankle
    sole_normal_G0 = np.array([0.0, 0.0, 1.0])  # sole faces inferior (+z)
    toe = np.array(axes.f_point_foot([0.3, 0.0], toe_G0)).ravel()
    assert toe[2] > toe_G0[2] + 0.04      # toes move down: plantarflexion
    n = axes.foot_rotation_np([0.0, 0.3]) @ sole_normal_G0
    assert n[0] > 0.15                    # sole turns medially (+x): inversion
    # the same signs as the XYZ Euler angles (+X plantarflexion, +Y inversion)
    assert kin.euler_xyz_from_R_np(axes.foot_rotation_np([0.3, 0.0]))[0] > 0.25
    assert kin.euler_xyz_from_R_np(axes.foot_rotation_np([0.0, 0.3]))[1] > 0.1


def test_axes_validation():
    with pytest.raises(AnkleRehabError, match="unit vector"):
        BiaxialAxes.from_axes([1.0, 0.1, 0.0], X_A, [0, 1, 0], X_S)
    with pytest.raises(AnkleRehabError, match="deg apart"):
        BiaxialAxes.from_axes([1, 0, 0], X_A, [1, 0, 0], X_S)
    with pytest.raises(AnkleRehabError, match="shape"):
        BiaxialAxes.from_axes([1, 0, 0], [0, 0], [0, 1, 0], X_S)
    with pytest.raises(AnkleRehabError, match="tilts"):
        BiaxialAxes.from_tilts([0.1, 0.2, 0.3])
    with pytest.raises(AnkleRehabError, match="subtalar_reference"):
        BiaxialAxes.from_tilts(TILTS_TABLE_4_3, subtalar_reference="talus")
    ax = BiaxialAxes.default()
    with pytest.raises(AnkleRehabError, match=r"q: expected"):
        ax.foot_rotation_np([0.1, 0.2, 0.3])
    with pytest.raises(AnkleRehabError, match="method"):
        ax.joint_angles(np.eye(3), method="newton")
    with pytest.raises(AttributeError):
        ax.axis_ankle_G = np.zeros(3)  # frozen
    with pytest.raises(ValueError):
        ax.axis_ankle_G[0] = 0.0  # read-only array


# --------------------------------------------------------------------------------- inverse kinematics

@pytest.mark.parametrize("rho", [TILTS_TABLE_4_1, TILTS_TABLE_4_3])
def test_mem_recovers_joint_angles_over_table_4_1_range(rho):
    axes = BiaxialAxes.from_tilts(rho)
    R_grid = kin.R_from_euler_xyz_np(GRID_XYZ)
    n = len(R_grid)
    mem = axes.f_mem.map(n)
    fk = axes.f_R_G_foot.map(n)
    q_true = np.array(mem(np.hstack(list(R_grid))))  # joint angles spanning the Table 4.1 orientations
    R_on = np.array(fk(q_true))                      # exactly biaxial orientations
    q_back = np.array(mem(R_on))
    assert np.abs(q_back - q_true).max() < 1e-12
    assert np.abs(q_true).max() > 0.5  # the range is really exercised


def test_table_4_1_mem_equals_least_squares():
    """Thesis Table 4.1: MEM and the optimisation agree on the whole grid (thesis: 5.3e-16, 3.3e-16)."""
    axes = BiaxialAxes.from_tilts(TILTS_TABLE_4_1)
    R_grid = kin.R_from_euler_xyz_np(GRID_XYZ[::4])  # 572 of the 2288 (all of them take ~10 s)
    worst = 0.0
    for R in R_grid:
        worst = max(worst, np.abs(axes.joint_angles(R, "mem") - axes.joint_angles(R, "lstsq", q0=[0.0, 0.0])).max())
    assert worst < 1e-7


def test_least_squares_best_fit_on_perturbed_rotations(axes):
    q = ca.SX.sym("q", 2)
    R_meas = ca.SX.sym("R", 3, 3)
    f_cost = ca.Function("c", [q, R_meas], [ca.sumsqr(axes.R_G_foot(q) - R_meas)])
    # its own generator: the module's shared one draws differently with the order pytest-xdist runs
    # the tests in, and a draw can then happen to lie almost on the biaxial surface
    rng = np.random.default_rng(4)
    for q_true in np.column_stack([rng.uniform(-0.8, 0.8, 15), rng.uniform(-0.6, 0.6, 15)]):
        noise = Rotation.from_rotvec(rng.normal(scale=3 * DEG, size=3)).as_matrix()
        R = noise @ axes.foot_rotation_np(q_true)
        q_ls = axes.joint_angles(R, "lstsq", q0=[0.0, 0.0])
        c_ls = float(f_cost(q_ls, R))
        assert c_ls > 1e-6  # really off the biaxial surface
        for dq in rng.normal(scale=1e-3, size=(20, 2)):
            assert c_ls <= float(f_cost(q_ls + dq, R)) + 1e-15
        # spec ch4 section 2.4: the MEM solution is a stationary point of the same cost
        np.testing.assert_allclose(axes.joint_angles(R, "mem"), q_ls, atol=1e-7)


def test_mem_is_exact_casadi_expression_with_derivatives(axes):
    rho = ca.SX.sym("rho", 4)
    R = ca.SX.sym("R", 3, 3)
    R_a, R_s = kin.frames_from_tilts(rho)
    q = kin.mem_joint_angles(R_a, R_s, R)
    J = ca.Function("J", [rho, R], [ca.jacobian(q, rho)])
    Rn = axes.foot_rotation_np([0.2, 0.1]) @ Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix()
    h = 1e-6
    f = ca.Function("f", [rho, R], [q])
    fd = np.column_stack([
        (np.array(f(np.array(TILTS_TABLE_4_3) + h * e, Rn)) - np.array(f(np.array(TILTS_TABLE_4_3) - h * e, Rn))).ravel() / (2 * h)
        for e in np.eye(4)
    ])
    np.testing.assert_allclose(np.array(J(TILTS_TABLE_4_3, Rn)), fd, atol=1e-8)


# --------------------------------------------------------------------------------- extended model

RHO_TABLE_4_4 = np.array([0.3, 0.1, 0.1047, -0.25, 0.15, 0.0185, 0.3, -0.15, 1.0519, 0.15, -0.25, 0.6658])


@pytest.mark.parametrize("dependence", ["euler_xyz", "joint"])
def test_extended_reduces_to_constant_model(dependence, axes):
    ext = ExtendedBiaxialAxes.from_constant(TILTS_TABLE_4_3, dependence)
    for q in random_q(5):
        np.testing.assert_allclose(ext.R_G_foot_np(q), axes.foot_rotation_np(q), atol=1e-14)
        np.testing.assert_allclose(ext.joint_angles(axes.foot_rotation_np(q)), q, atol=1e-12)


@pytest.mark.parametrize("dependence", ["euler_xyz", "joint"])
def test_extended_forward_inverse_consistent(dependence):
    ext = ExtendedBiaxialAxes(RHO_TABLE_4_4, dependence)
    for q in random_q(8):
        R = ext.R_G_foot_np(q)
        np.testing.assert_allclose(ext.joint_angles(R), q, atol=1e-10)
        # the tilts really depend on the configuration, and the fixed point is honoured
        u, v = (q if dependence == "joint" else kin.euler_xyz_from_R_np(R)[:2])
        local = ext.axes_at(u, v)
        np.testing.assert_allclose(local.foot_rotation_np(q), R, atol=1e-12)
    assert np.abs(ext.R_G_foot_np([0.5, 0.4]) - BiaxialAxes.from_tilts(RHO_TABLE_4_4[2::3]).foot_rotation_np([0.5, 0.4])).max() > 1e-2


def test_extended_validation():
    with pytest.raises(AnkleRehabError, match="12 finite"):
        ExtendedBiaxialAxes(np.zeros(4))
    with pytest.raises(AnkleRehabError, match="dependence"):
        ExtendedBiaxialAxes(RHO_TABLE_4_4, "euler_zxy")


def test_chain_with_symbolic_axes_matches_the_parameter_object(axes):
    """Sensitivity/identification use: tilts and joint centres as CasADi symbols."""
    rho, x_A, x_S, q, p = (ca.MX.sym(n, k) for n, k in (("rho", 4), ("x_A", 3), ("x_S", 3), ("q", 2), ("p", 3)))
    u_a, u_s = kin.axes_from_tilts(rho)
    x = kin.point_foot(u_a, x_A, u_s, x_S, q, p)
    f = ca.Function("f", [rho, x_A, x_S, q, p], [x, ca.jacobian(x, rho)])
    qn, pn = np.array([0.25, -0.15]), np.array([0.02, 0.15, 0.05])
    xn, J = f(TILTS_TABLE_4_3, X_A, X_S, qn, pn)
    np.testing.assert_allclose(np.array(xn).ravel(), np.array(axes.f_point_foot(qn, pn)).ravel(), atol=1e-15)
    assert np.all(np.isfinite(np.array(J))) and np.abs(np.array(J)).max() > 1e-3
