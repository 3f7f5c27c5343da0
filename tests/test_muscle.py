"""Tests of the Hill muscle-tendon unit (spec ch5_ch6 Sec. 3, Sec. 11.2)."""
import casadi as ca
import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq

from biomech import muscle as mu

# soleus-like parameters (gait2392, spec Sec. 3.3)
F_MAX, L_OPT, L_TS, PEN = 2839.0, 0.050, 0.250, 0.43633231
V_MAX = 10.0 * L_OPT
C_PE = 0.1 * F_MAX / V_MAX
COS = np.cos(PEN)
L_SLACK = L_TS + L_OPT * COS  # MTU length below which the passive MTU is slack


# ---------------------------------------------------------------- curves
@pytest.mark.parametrize("curve,x,y", [
    (mu.tendon_force_strain, [0.01, 0.0123, 0.02, 0.033], [0.1528, 0.2270, 0.5256, 1.0307]),
    (mu.active_force_length, [1.0, 0.5], [0.9989, 0.1798]),
    (mu.passive_force_length, [1.2, 1.5, 1.6], [0.12, 1.17, 2.0]),
])
def test_spline_reference_values(curve, x, y):
    np.testing.assert_allclose(curve(np.array(x)), y, atol=6e-5)


def test_active_curve_maximum():
    x = np.linspace(0.95, 1.05, 2001)
    f = mu.active_force_length(x)
    assert f.max() == pytest.approx(0.99919, abs=1e-5)
    assert x[np.argmax(f)] == pytest.approx(1.009, abs=1e-3)


@pytest.mark.parametrize("curve", [mu.TENDON_CURVE, mu.ACTIVE_FL_CURVE, mu.PASSIVE_FL_CURVE])
def test_spline_exact_to_scipy_with_derivatives(curve):
    ref = CubicSpline(curve.x, curve.y, bc_type="natural")
    s = ca.SX.sym("s")
    e = curve.raw_function(s)
    f = ca.Function("f", [s], [e, ca.jacobian(e, s), ca.hessian(e, s)[0]]).map(1)
    xs = np.concatenate([np.linspace(curve.x[0] - 1, curve.x[-1] + 1, 3001), np.asarray(curve.x)])
    for k, out in enumerate(f.map(len(xs))(xs.reshape(1, -1))):
        np.testing.assert_allclose(np.asarray(out).ravel(), ref(xs, k), rtol=1e-11,
                                   atol=1e-11 * max(1.0, np.abs(ref(xs, k)).max()))
    # clamped public curve: >= 0 and equals max(spline, 0)
    clamped = curve(xs)
    assert np.all(clamped >= 0.0)
    np.testing.assert_allclose(clamped, np.maximum(ref(xs), 0.0), atol=1e-10)


def test_spline_symbolic_mx():
    x = ca.MX.sym("x")
    f = ca.Function("f", [x], [mu.tendon_force_strain(x)])
    assert float(f(0.02)) == pytest.approx(mu.tendon_force_strain(0.02), rel=1e-15)


# ---------------------------------------------------------------- force-velocity
def test_alpha_beta_rule():
    alpha, beta = mu.force_velocity_alpha_beta()
    assert (alpha, beta) == pytest.approx((11.25, 6.25))
    alpha, beta = mu.force_velocity_alpha_beta(0.3, 1.5)
    assert alpha - beta == pytest.approx(1 + 1 / 0.3) and alpha / beta == pytest.approx(1.5)


def test_force_velocity_values():
    assert mu.force_velocity(0.0) == 1.0
    assert mu.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-15)
    assert mu.force_velocity(1e9) == pytest.approx(1.8, rel=1e-7)
    v = np.linspace(-1, 5, 200)
    assert np.all(np.diff(mu.force_velocity(v)) > 0)   # monotonic


def test_force_velocity_C1_at_zero_and_finite_everywhere():
    v = ca.SX.sym("v")
    d = ca.Function("d", [v], [ca.jacobian(mu.force_velocity(v), v)])
    slope = 1 + 1 / 0.25
    assert float(d(-1e-12)) == pytest.approx(slope, rel=1e-9)
    assert float(d(0.0)) == pytest.approx(slope, rel=1e-12)
    assert float(d(1e-12)) == pytest.approx(slope, rel=1e-9)
    # the shortening branch has a pole at v = a_f: the clamped unused branch must not leak NaN
    for x in (0.25, 1.0, -0.999, 100.0):
        assert np.isfinite(float(d(x)))


# ---------------------------------------------------------------- fibre velocity (5.15)-(5.17)
def _random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    l_ce = rng.uniform(0.4, 1.7, n) * L_OPT
    l_mt = L_TS * (1 + rng.uniform(-0.01, 0.05, n)) + l_ce * COS
    act = rng.uniform(0.0, 1.0, n)
    act[: n // 10] = 0.0
    return l_mt, l_ce, act


def test_closed_form_root_satisfies_5_15_and_sign_rule():
    l_mt, l_ce, act = _random_states(3000)
    v = mu.fiber_velocity(l_mt, l_ce, act, F_MAX, L_OPT, L_TS, PEN)
    res = mu.equilibrium_residual(l_mt, l_ce, v, act, F_MAX, L_OPT, L_TS, PEN)
    assert np.all(np.isfinite(v))
    assert np.abs(res).max() < 1e-9 * F_MAX
    ln = l_ce / L_OPT
    Ft = (mu.tendon_force(l_mt, l_ce, F_MAX, L_TS, PEN)
          - F_MAX * (act * mu.active_force_length(ln) + mu.passive_force_length(ln)) * COS)
    assert np.all(np.sign(v) == np.sign(Ft))
    assert (v > 0).sum() > 100 and (v < 0).sum() > 100   # both branches exercised


def test_explicit_velocity_parameters_match_defaults():
    l_mt, l_ce, act = _random_states(50, seed=3)
    v0 = mu.fiber_velocity(l_mt, l_ce, act, F_MAX, L_OPT, L_TS, PEN)
    v1 = mu.fiber_velocity(l_mt, l_ce, act, F_MAX, L_OPT, L_TS, PEN, V_MAX, C_PE, 0.25, 1.8)
    np.testing.assert_allclose(v0, v1, rtol=1e-14)
    v2 = mu.fiber_velocity(l_mt, l_ce, act, F_MAX, L_OPT, L_TS, PEN, V_MAX, 3 * C_PE)
    res = mu.equilibrium_residual(l_mt, l_ce, v2, act, F_MAX, L_OPT, L_TS, PEN, V_MAX, 3 * C_PE)
    assert np.abs(res).max() < 1e-9 * F_MAX


def test_zero_activation_is_a_damper():
    l_mt, l_ce, _ = _random_states(500, seed=1)
    v = mu.fiber_velocity(l_mt, l_ce, 0.0, F_MAX, L_OPT, L_TS, PEN)
    P = mu.tendon_force(l_mt, l_ce, F_MAX, L_TS, PEN) - F_MAX * mu.passive_force_length(l_ce / L_OPT) * COS
    np.testing.assert_allclose(v, P / (C_PE * COS), rtol=1e-10, atol=1e-14)


def test_fiber_velocity_symbolic_derivatives_finite_and_match_fd():
    x = ca.MX.sym("x", 3)
    v = mu.fiber_velocity(x[0], x[1], x[2], F_MAX, L_OPT, L_TS, PEN)
    J = ca.Function("J", [x], [v, ca.jacobian(v, x)])
    l_mt, l_ce, act = _random_states(20, seed=2)
    for p in zip(l_mt, l_ce, act):
        p = np.array(p)
        _, jac = J(p)
        jac = np.asarray(jac).ravel()
        h = np.array([1e-7, 1e-7, 1e-6])
        fd = [(float(J(p + h[i] * e)[0]) - float(J(p - h[i] * e)[0])) / (2 * h[i])
              for i, e in enumerate(np.eye(3))]
        assert np.all(np.isfinite(jac))
        np.testing.assert_allclose(jac, fd, rtol=1e-4, atol=1e-6 * np.abs(jac).max())


# ---------------------------------------------------------------- static passive equilibrium
def test_static_equilibrium_balances_and_matches_bracketed_root():
    l_mt = L_SLACK + np.linspace(1e-6, 0.06, 40)
    l_ce = mu.static_passive_fiber_length(l_mt, F_MAX, L_OPT, L_TS, PEN)
    F = mu.static_passive_force(l_mt, F_MAX, L_OPT, L_TS, PEN)
    ft = mu.tendon_force(l_mt, l_ce, F_MAX, L_TS, PEN)
    fpe = F_MAX * mu.passive_force_length(l_ce / L_OPT) * COS
    np.testing.assert_allclose(F, ft, rtol=1e-13)
    assert np.abs(ft - fpe).max() < 1e-10 * F_MAX
    assert np.all(np.diff(F) > 0) and F[-1] > F_MAX   # stiffening, reaches beyond F_max
    # independent scalar root-find (brentq) on the same (5.15) residual with act = 0, l_ce_dot = 0
    for lm, lc in zip(l_mt[::8], l_ce[::8]):
        r = lambda x: mu.equilibrium_residual(lm, x * L_OPT, 0.0, 0.0, F_MAX, L_OPT, L_TS, PEN)
        root = brentq(r, 1.0, (lm - L_TS) / (L_OPT * COS), xtol=1e-15)
        assert lc / L_OPT == pytest.approx(root, abs=1e-10)


def test_static_force_zero_when_slack_and_continuous():
    l_mt = L_SLACK - np.array([0.05, 0.01, 1e-9, 0.0])
    assert np.all(mu.static_passive_force(l_mt, F_MAX, L_OPT, L_TS, PEN) == 0.0)
    l_ce = mu.static_passive_fiber_length(l_mt, F_MAX, L_OPT, L_TS, PEN)
    np.testing.assert_allclose(l_ce, (l_mt - L_TS) / COS, rtol=1e-14)   # tendon at slack length
    above = mu.static_passive_fiber_length(L_SLACK + 1e-9, F_MAX, L_OPT, L_TS, PEN)
    assert above == pytest.approx(L_OPT, abs=1e-8)


def test_static_robust_over_gait2392_parameter_ranges():
    # all gait2392 muscles (l_opt, l_ts, pennation), l_mt from just taut to far beyond f_pe's plateau
    muscles = [(0.060, 0.390, 0.2967), (0.064, 0.38, 0.1396), (0.05, 0.25, 0.4363), (0.031, 0.31, 0.2094),
               (0.034, 0.4, 0.1222), (0.043, 0.38, 0.1745), (0.098, 0.223, 0.0873), (0.05, 0.161, 0.0873),
               (0.049, 0.345, 0.1745), (0.079, 0.1, 0.2269), (0.102, 0.345, 0.1396), (0.111, 0.305, 0.1047)]
    rows = []
    for lo, lts, pen in muscles:
        for d in np.concatenate([np.geomspace(1e-10, 0.3, 60), np.linspace(0.0, 0.08, 60)]):
            rows.append((lts + lo * np.cos(pen) + d, lo, lts, pen))
    l_mt, lo, lts, pen = np.array(rows).T
    l_ce = mu.static_passive_fiber_length(l_mt, 1.0, lo, lts, pen)
    ft = mu.tendon_force(l_mt, l_ce, 1.0, lts, pen)
    fpe = mu.passive_force_length(l_ce / lo) * np.cos(pen)
    assert np.all(np.isfinite(l_ce))
    assert np.abs(ft - fpe).max() < 1e-11


def test_static_solver_converged_for_perturbed_parameters():
    """The unrolled solve has a fixed number of steps: it must reach the root to rounding for any
    plausible muscle (gait2392 parameters each scaled by 0.6-1.4), compared with a solve of many
    more steps and with the (5.15) balance."""
    reference = mu._build_static_solver(40)
    rng = np.random.default_rng(7)
    base = np.array([(0.060, 0.390, 0.2967), (0.05, 0.25, 0.4363), (0.031, 0.31, 0.2094),
                     (0.098, 0.223, 0.0873), (0.079, 0.1, 0.2269), (0.102, 0.345, 0.1396)])
    for _ in range(40):
        lo, lts, pen = base[rng.integers(len(base))] * rng.uniform(0.6, 1.4, 3)
        c = np.cos(pen)
        l_mt = np.concatenate([lts + lo * c * (1 + np.geomspace(1e-12, 1e-2, 30)),
                               np.linspace(lts + lo * c, 1.08 * lts + 1.8 * lo * c, 300)])
        l_ce = mu.static_passive_fiber_length(l_mt, 1.0, lo, lts, pen)
        l_ref = np.asarray(reference(l_mt[None, :], lo, lts, pen)[0]).ravel()
        assert np.abs(l_ce - l_ref).max() < 1e-12 * lo
        ft = mu.tendon_force(l_mt, l_ce, 1.0, lts, pen)
        assert np.abs(ft - mu.passive_force_length(l_ce / lo) * c).max() < 1e-11


def test_static_exact_derivatives_equal_finite_differences():
    p = ca.MX.sym("p", 5)  # l_mt, F_max, l_opt, l_ts, pennation
    F = mu.static_passive_force(p[0], p[1], p[2], p[3], p[4])
    fun = ca.Function("F", [p], [F, ca.jacobian(F, p)])
    H = ca.Function("H", [p], [ca.hessian(F, p)[0]])
    for dl in (0.002, 0.01, 0.025, 0.05):   # low stretch, knee region, f_pe plateau
        p0 = np.array([L_SLACK + dl, F_MAX, L_OPT, L_TS, PEN])
        _, jac = fun(p0)
        jac = np.asarray(jac).ravel()
        h = 1e-6 * np.abs(p0)
        fd = np.array([(float(fun(p0 + h[i] * e)[0]) - float(fun(p0 - h[i] * e)[0])) / (2 * h[i])
                       for i, e in enumerate(np.eye(5))])
        np.testing.assert_allclose(jac, fd, rtol=2e-5)
        # second derivatives: FD of the exact gradient
        hess = np.asarray(H(p0))
        fdh = np.array([(np.asarray(fun(p0 + h[i] * e)[1]).ravel() - np.asarray(fun(p0 - h[i] * e)[1]).ravel())
                        / (2 * h[i]) for i, e in enumerate(np.eye(5))])
        np.testing.assert_allclose(hess, fdh, rtol=1e-3, atol=1e-6 * np.abs(hess).max())
    # slack: the force and its gradient are exactly zero, no NaN
    F0, J0 = fun(np.array([L_SLACK - 0.01, F_MAX, L_OPT, L_TS, PEN]))
    assert float(F0) == 0.0 and np.all(np.asarray(J0) == 0.0)


def test_static_works_with_map_and_sx_expand():
    x = ca.MX.sym("x")
    f = ca.Function("f", [x], [mu.static_passive_force(x, F_MAX, L_OPT, L_TS, PEN)])
    l_mt = L_SLACK + np.linspace(-0.01, 0.04, 1000)
    mapped = np.asarray(f.map(1000, "thread", 2)(l_mt.reshape(1, -1))).ravel()
    expanded = np.asarray(f.expand().map(1000)(l_mt.reshape(1, -1))).ravel()
    direct = mu.static_passive_force(l_mt, F_MAX, L_OPT, L_TS, PEN)
    np.testing.assert_array_equal(mapped, direct)
    np.testing.assert_allclose(expanded, direct, rtol=1e-14, atol=1e-9)


# ---------------------------------------------------------------- activation
def test_activation_filter():
    assert mu.activation_rate(0.2, 1.0) == pytest.approx(0.8 / 0.01)
    assert mu.activation_rate(0.8, 0.0) == pytest.approx(-0.8 / 0.04)
    assert mu.activation_rate(0.5, 0.5) == 0.0
    assert mu.activation_rate(0.0, 1.0, 0.05, 0.05) == pytest.approx(20.0)
