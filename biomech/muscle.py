"""Hill-type muscle-tendon unit (thesis Sec. 5.2.2), written once in CasADi.

Structure: tendon (series elastic, f_t) in series with the fibre = contractile element (f_ce, f_v)
parallel to a passive element (f_pe + linear damper c_pe); constant pennation angle theta.

- l_mt = l_t + l_ce cos(theta)                    (5.11) [RECON]
- F_MT = F_T = (F_CE + F_PE) cos(theta)             (5.12) [RECON]
- F_T = F_max f_t((l_t - l_ts) / l_ts)               (5.13)
- F_CE = a F_max f_v(l_ce_dot) f_ce(l_ce / l_opt)    (5.9)
- F_PE = F_max f_pe(l_ce / l_opt) + c_pe l_ce_dot    (5.14)

All functions take plain (symbolic) scalars, so every parameter can be an optimisation or
sensitivity parameter; with floats / numpy arrays they evaluate the same expression through a
cached ``casadi.Function`` (see ``biomech.ligament.casadi_law``). SI units: N, m, m/s, s.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from biomech.ligament import casadi_law

# --------------------------------------------------------------------------------------------------
# documented defaults
# --------------------------------------------------------------------------------------------------
A_F_DEFAULT = 0.25     # assumed (not in the thesis): the usual Hill/Winters shape constant of (5.10)
F_ECC_DEFAULT = 1.8    # assumed (not in the thesis): eccentric force limit f_v(inf) = alpha/beta
MAX_CONTRACTION_VELOCITY_DEFAULT = 10.0  # [EXT gait2392] v_max = 10 l_opt / s
DAMPING_DEFAULT = 0.1  # assumed (not in the thesis): c_pe = 0.1 F_max / v_max (OpenSim Schutte1993)
TAU_ACT_DEFAULT = 0.01    # s, assumed (not in the thesis): activation time constant (OpenSim-like)
TAU_DEACT_DEFAULT = 0.04  # s, assumed (not in the thesis): deactivation time constant


# --------------------------------------------------------------------------------------------------
# OpenSim default curves as natural cubic splines (external to the thesis, which gives none)
# --------------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _mapped(function, n):
    return function.map(n)


def _clamp0(expr):
    """max(expr, 0) with the derivative of expr at a tie (casadi.fmax would give half of it)."""
    return ca.if_else(expr >= 0, expr, 0.0)


@dataclass(frozen=True)
class SplineCurve:
    """A natural cubic spline through data points, as one CasADi expression.

    The coefficients are computed once with scipy ``CubicSpline(bc_type="natural")``; the piecewise
    polynomial (including scipy's end-polynomial extrapolation) selects its piece's coefficients
    with ``if_else`` over the breakpoints, Horner form in the local coordinate, so it equals scipy's spline to
    rounding and is C2 (hence exact first/second derivatives for the NLP). The result is clamped at
    >= 0 [assumed: the splines undershoot slightly].
    """

    name: str
    x: tuple
    y: tuple

    # built on first use (cached on the instance): importing this module stays free of scipy's
    # interpolate (a fifth of a second), which a model loaded from the cache never needs
    @functools.cached_property
    def raw_function(self) -> ca.Function:
        s = ca.SX.sym("x")
        return ca.Function(self.name + "_raw", [s], [self.expression(s)])

    @functools.cached_property
    def function(self) -> ca.Function:
        s = ca.SX.sym("x")
        return ca.Function(self.name, [s], [_clamp0(self.expression(s))])

    def expression(self, s, lo=-np.inf, hi=np.inf):
        """Unclamped spline expression at s. With (lo, hi), only the pieces overlapping [lo, hi]
        are emitted: identical on that domain, cheaper (used inside the static solver)."""
        from scipy.interpolate import CubicSpline  # noqa: PLC0415

        spline = CubicSpline(np.asarray(self.x, float), np.asarray(self.y, float), bc_type="natural")
        knots, c = spline.x, spline.c
        n = len(knots) - 1
        first = max(0, int(np.searchsorted(knots, lo, side="right")) - 1)
        last = min(n - 1, int(np.searchsorted(knots, hi, side="left")) - 1) if np.isfinite(hi) else n - 1
        last = max(first, last)

        # the piece is selected by its coefficients (exact: each if_else picks one constant),
        # then one Horner evaluation: about 2/3 of the instructions of evaluating every piece
        knot = float(knots[first])
        coef = [float(c[j, first]) for j in range(4)]
        for i in range(first + 1, last + 1):
            in_piece = s >= float(knots[i])
            knot = ca.if_else(in_piece, float(knots[i]), knot)
            coef = [ca.if_else(in_piece, float(c[j, i]), coef[j]) for j in range(4)]
        t = s - knot
        return ((coef[0] * t + coef[1]) * t + coef[2]) * t + coef[3]

    def __call__(self, x):
        if isinstance(x, (ca.SX, ca.MX)):
            return self.function(x)   # SX: inlined; MX: one call node
        out = _mapped(self.function, int(np.size(x)))(np.reshape(np.asarray(x, float), (1, -1)))
        out = np.asarray(out).reshape(np.shape(x))
        return float(out) if out.ndim == 0 else out


TENDON_CURVE = SplineCurve(  # x = tendon strain (l_t - l_ts)/l_ts, y = F_T / F_max
    "f_t",
    (-10, -0.002, -0.001, 0, 0.00131, 0.00281, 0.00431, 0.00581, 0.00731, 0.00881, 0.0103, 0.0118,
     0.0123, 9.2, 9.201, 9.202, 20),
    (0, 0, 0, 0, 0.0108, 0.0257, 0.0435, 0.0652, 0.0915, 0.123, 0.161, 0.208, 0.227, 345, 345, 345,
     345))
ACTIVE_FL_CURVE = SplineCurve(  # x = l_ce / l_opt
    "f_ce",
    (-5.307692, -4.307692, -1.923077, -0.884615, -0.269231, 0.230769, 0.461538, 0.52725, 0.62875,
     0.71875, 0.86125, 1.045, 1.2175, 1.43875, 1.5, 1.615385, 2.0, 2.961538, 3.692308, 5.461538,
     9.901902),
    (0.012188, 0.021899, 0.036466, 0.052493, 0.075312, 0.114158, 0.157859, 0.226667, 0.636667,
     0.856667, 0.95, 0.993333, 0.77, 0.246667, 0.193821, 0.133252, 0.072683, 0.044417, 0.036341,
     0.021899, 0.007332))
PASSIVE_FL_CURVE = SplineCurve(  # x = l_ce / l_opt
    "f_pe",
    (-5, 0.998, 0.999, 1, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.601, 1.602, 5),
    (0, 0, 0, 0, 0.035, 0.12, 0.26, 0.55, 1.17, 2, 2, 2, 2))


def tendon_force_strain(eps_t):
    """f_t: normalised tendon force F_T/F_max vs tendon strain (OpenSim default, >= 0)."""
    return TENDON_CURVE(eps_t)


def active_force_length(l_norm):
    """f_ce: normalised active force vs l_ce/l_opt (OpenSim default, >= 0)."""
    return ACTIVE_FL_CURVE(l_norm)


def passive_force_length(l_norm):
    """f_pe: normalised passive fibre force vs l_ce/l_opt (OpenSim default, >= 0)."""
    return PASSIVE_FL_CURVE(l_norm)


# --------------------------------------------------------------------------------------------------
# force-velocity (5.10)
# --------------------------------------------------------------------------------------------------
@casadi_law()
def force_velocity_alpha_beta(a_f=A_F_DEFAULT, F_ecc=F_ECC_DEFAULT):
    """(alpha, beta) of the lengthening branch of (5.10) [inferred: the thesis gives no values].

    C1 at zero velocity needs alpha - beta = 1 + 1/a_f; the eccentric limit is alpha/beta = F_ecc.
    Defaults give beta = 6.25, alpha = 11.25.
    """
    beta = (1.0 + 1.0 / a_f) / (F_ecc - 1.0)
    return F_ecc * beta, beta


@casadi_law()
def force_velocity(v_norm, a_f=A_F_DEFAULT, F_ecc=F_ECC_DEFAULT):
    """(5.10) f_v(v) with v = l_ce_dot / v_max (negative = shortening).

    Shortening: (1 + v)/(1 - v/a_f); lengthening: (1 + alpha v)/(1 + beta v). Each branch sees its
    velocity clamped to its own sign so that the unused branch of ``if_else`` has no pole (the
    shortening branch has one at v = a_f). f_v < 0 for v < -1 (faster than v_max) as printed.
    """
    alpha, beta = force_velocity_alpha_beta.builder(a_f, F_ecc)
    # if_else clamps, not fmin/fmax: CasADi gives fmax a 1/2 derivative at the tie, which would
    # halve the slope at v = 0
    vs = ca.if_else(v_norm < 0, v_norm, 0.0)
    vl = ca.if_else(v_norm >= 0, v_norm, 0.0)
    return ca.if_else(v_norm < 0, (1.0 + vs) / (1.0 - vs / a_f), (1.0 + alpha * vl) / (1.0 + beta * vl))


# --------------------------------------------------------------------------------------------------
# MTU forces and the fibre velocity (5.13)-(5.17)
# --------------------------------------------------------------------------------------------------
def _v_max(l_opt, v_max):
    return MAX_CONTRACTION_VELOCITY_DEFAULT * l_opt if v_max is None else v_max


def _c_pe(F_max, v_max, c_pe):
    return DAMPING_DEFAULT * F_max / v_max if c_pe is None else c_pe


@casadi_law()
def tendon_force(l_mt, l_ce, F_max, l_ts, pennation):
    """(5.13) F_T = F_max f_t(eps_t), eps_t = (l_mt - l_ce cos(theta) - l_ts) / l_ts [N]. = F_MT."""
    return F_max * TENDON_CURVE((l_mt - l_ce * ca.cos(pennation) - l_ts) / l_ts)


@casadi_law()
def equilibrium_residual(l_mt, l_ce, l_ce_dot, activation, F_max, l_opt, l_ts, pennation,
                         v_max=None, c_pe=None, a_f=A_F_DEFAULT, F_ecc=F_ECC_DEFAULT):
    """(5.15) residual F_T - [a F_max f_v f_ce + F_max f_pe + c_pe l_ce_dot] cos(theta) [N].

    Zero on the fibre-velocity manifold; usable as an implicit (collocation) form of the MTU state
    equation. v_max=None -> 10 l_opt/s; c_pe=None -> 0.1 F_max / v_max (assumptions, see top).
    """
    v_max = _v_max(l_opt, v_max)
    c_pe = _c_pe(F_max, v_max, c_pe)
    ln = l_ce / l_opt
    cos_t = ca.cos(pennation)
    fv = force_velocity.builder(l_ce_dot / v_max, a_f, F_ecc)
    F_fibre = activation * F_max * fv * ACTIVE_FL_CURVE(ln) + F_max * PASSIVE_FL_CURVE(ln) \
        + c_pe * l_ce_dot
    return tendon_force.builder(l_mt, l_ce, F_max, l_ts, pennation) - F_fibre * cos_t


@casadi_law()
def fiber_velocity(l_mt, l_ce, activation, F_max, l_opt, l_ts, pennation, v_max=None, c_pe=None,
                   a_f=A_F_DEFAULT, F_ecc=F_ECC_DEFAULT):
    """MTU state equation: l_ce_dot [m/s] solving (5.15) in closed form [inferred from (5.9)-(5.15)].

    With x = l_ce_dot / v_max, P = F_T - F_max f_pe cos(theta), D = c_pe v_max cos(theta),
    K = a F_max f_ce cos(theta) and F~ = P - K (5.17), sign(x) = sign(F~) selects the branch:
    - F~ < 0 (shortening): (D/a_f) x^2 - (P/a_f + D + K) x + F~ = 0, the unique negative root;
    - F~ >= 0 (lengthening): -D beta x^2 + (P beta - D - K alpha) x + F~ = 0, the root >= 0.
    Roots are taken in the cancellation-free form (the "citardauq" variant where -b and the square
    root have equal signs), and each branch sees F~ clamped to its own sign so its discriminant is
    never negative in the unused if_else branch. Needs c_pe > 0. activation = 0 gives x = P/D (a
    pure damper). v_max=None -> 10 l_opt/s; c_pe=None -> 0.1 F_max / v_max (assumptions).
    """
    v_max = _v_max(l_opt, v_max)
    c_pe = _c_pe(F_max, v_max, c_pe)
    alpha, beta = force_velocity_alpha_beta.builder(a_f, F_ecc)
    ln = l_ce / l_opt
    cos_t = ca.cos(pennation)
    F_T = tendon_force.builder(l_mt, l_ce, F_max, l_ts, pennation)
    P = F_T - F_max * PASSIVE_FL_CURVE(ln) * cos_t
    D = c_pe * v_max * cos_t
    K = activation * F_max * ACTIVE_FL_CURVE(ln) * cos_t
    Ft = P - K

    # shortening: a x^2 + b x + c = 0 with a > 0, c <= 0
    a_s, b_s, c_s = D / a_f, -(P / a_f + D + K), ca.if_else(Ft < 0, Ft, 0.0)
    s_s = ca.sqrt(b_s * b_s - 4.0 * a_s * c_s)
    x_s = ca.if_else(b_s <= 0, 2.0 * c_s / ca.fmax(s_s - b_s, 1e-300), (-b_s - s_s) / (2.0 * a_s))
    # lengthening, multiplied by -1: a x^2 + b x + c = 0 with a > 0, c <= 0, root >= 0
    a_l, b_l, c_l = D * beta, -(P * beta - D - K * alpha), -ca.if_else(Ft >= 0, Ft, 0.0)
    s_l = ca.sqrt(b_l * b_l - 4.0 * a_l * c_l)
    x_l = ca.if_else(b_l >= 0, 2.0 * c_l / ca.fmin(-b_l - s_l, -1e-300), (-b_l + s_l) / (2.0 * a_l))
    return v_max * ca.if_else(Ft < 0, x_s, x_l)


# --------------------------------------------------------------------------------------------------
# static passive equilibrium (activation 0, l_ce_dot = 0; thesis Sec. 5.2.2, used in Sec. 6.2/6.3, Ch. 9)
# --------------------------------------------------------------------------------------------------
# Why an unrolled, safeguarded Newton solve instead of casadi.rootfinder:
# - it is a plain SX expression, so it works with SX and MX arguments, inside Function.map(N), with
#   expand=True and code generation (rootfinder has no SX evaluation);
# - cost is fixed and small (9 residual evaluations on domain-restricted spline pieces);
# - derivatives are exact: the last two iterations are plain Newton steps x+ = x - r/r'. At a
#   converged x (|r| ~ 1e-14) the derivative of a Newton step w.r.t. any parameter is -r_p/r', the
#   implicit-function-theorem derivative, whatever the derivative of x; a second Newton step makes
#   second derivatives exact as well. Tests compare against finite differences.
# The residual r(l~) = f_t(eps_t(l~)) - f_pe(l~) cos(theta), l~ = l_ce/l_opt, is strictly decreasing.
# Root bracket: l~ >= 1 (f_pe = 0 below) and eps_t >= 0 (f_t(0) = 0), and eps_t <= _EPS_T_MAX where
# f_t exceeds max f_pe (2.008), so the bracket is [max(1, l~(eps_max)), l~(eps_t = 0)].
# Safeguard (Numerical Recipes "rtsafe"): bisect when Newton leaves the bracket or does not halve
# the step, which happens at the sharp knee of f_pe at l~ = 1.6; never bisect once the step < 1e-10
# (unrolled iterations cannot stop, so a converged point must stay put).
_N_SAFE_STEPS = 7  # 6 already converge to 3e-11 l_opt over gait2392 parameters +-40 % (tested)
_N_NEWTON_POLISH = 2


@functools.lru_cache(maxsize=None)
def _tendon_strain_max():
    grid = np.linspace(0.0, 0.2, 20001)
    ft = TENDON_CURVE(grid)
    return float(grid[np.argmax(ft >= 2.05)])   # margin over max f_pe = 2.008 (cos(theta) <= 1)


def _build_static_solver(n_safe_steps=_N_SAFE_STEPS):
    _EPS_T_MAX = _tendon_strain_max()
    s = ca.SX.sym("s")
    ft = _clamp0(TENDON_CURVE.expression(s, 0.0, _EPS_T_MAX))
    fpe = _clamp0(PASSIVE_FL_CURVE.expression(s, 1.0, np.inf))
    FT = ca.Function("f_t_d", [s], [ft, ca.jacobian(ft, s)])
    FPE = ca.Function("f_pe_d", [s], [fpe, ca.jacobian(fpe, s)])

    l_mt, l_opt, l_ts, pen = (ca.SX.sym(n) for n in ("l_mt", "l_opt", "l_ts", "pennation"))
    cos_t = ca.cos(pen)
    taut = l_mt > l_ts + l_opt * cos_t
    # the slack case is returned explicitly below; solve a well-posed stand-in so that the unused
    # branch stays finite (and has zero derivative w.r.t. l_mt)
    L = ca.if_else(taut, l_mt, l_ts + 1.2 * l_opt * cos_t)

    def res(x):
        f1, d1 = FT((L - x * l_opt * cos_t - l_ts) / l_ts)
        f2, d2 = FPE(x)
        return f1 - f2 * cos_t, -d1 * l_opt * cos_t / l_ts - d2 * cos_t

    lo = ca.fmax(1.0, (L - l_ts * (1.0 + _EPS_T_MAX)) / (l_opt * cos_t))
    hi = (L - l_ts) / (l_opt * cos_t)
    x = 0.5 * (lo + hi)
    dx_old = dx = hi - lo
    for _ in range(n_safe_steps):
        r, dr = res(x)
        lo, hi = ca.if_else(r > 0, x, lo), ca.if_else(r > 0, hi, x)
        step = r / ca.fmin(dr, -1e-12)
        x_newton = x - step
        newton_ok = ca.logic_or(
            ca.logic_and(ca.logic_and(x_newton > lo, x_newton < hi), ca.fabs(2.0 * step) <= ca.fabs(dx_old)),
            ca.fabs(step) < 1e-10)
        dx_old, dx = dx, ca.if_else(newton_ok, step, 0.5 * (hi - lo))
        x = ca.if_else(newton_ok, x_newton, 0.5 * (lo + hi))
    for _ in range(_N_NEWTON_POLISH):
        r, dr = res(x)
        x = x - r / ca.fmin(dr, -1e-12)
    f_norm, _ = FT((L - x * l_opt * cos_t - l_ts) / l_ts)
    l_ce = ca.if_else(taut, x * l_opt, (l_mt - l_ts) / cos_t)
    f_norm = ca.if_else(taut, f_norm, 0.0)
    return ca.Function("static_passive_mtu", [l_mt, l_opt, l_ts, pen], [l_ce, f_norm],
                       ["l_mt", "l_opt", "l_ts", "pennation"], ["l_ce", "f_norm"])


@functools.lru_cache(maxsize=None)
def _static_solver():
    """The default static solver, built on first use (not at import: see SplineCurve)."""
    return _build_static_solver()


@casadi_law()
def static_passive_fiber_length(l_mt, F_max, l_opt, l_ts, pennation):
    """Fibre length l_ce [m] of the passive MTU at rest: f_t(l_mt - l_ce cos(theta)) = f_pe(l_ce) cos(theta).

    Activation 0 and l_ce_dot = 0 (thesis Sec. 5.2.2). F_max cancels from the equilibrium; it is an
    (unused) argument only so that the signature matches static_passive_force. If l_mt <= l_ts + l_opt cos(theta)
    the MTU is slack (force 0, l_ce not unique); then [ASSUMPTION] the tendon sits at its slack length
    and l_ce = (l_mt - l_ts)/cos(theta), which is continuous with the taut solution at the boundary.
    """
    del F_max  # cancels
    return _static_solver()(l_mt, l_opt, l_ts, pennation)[0]


@casadi_law()
def static_passive_force(l_mt, F_max, l_opt, l_ts, pennation):
    """Static passive MTU (= tendon) force [N], activation 0, l_ce_dot = 0; exactly 0 when slack."""
    return F_max * _static_solver()(l_mt, l_opt, l_ts, pennation)[1]


@casadi_law()
def activation_rate(a, u, tau_act=TAU_ACT_DEFAULT, tau_deact=TAU_DEACT_DEFAULT):
    """First-order activation filter a_dot = (u - a)/tau, tau = tau_act if u > a else tau_deact.

    [assumed: the thesis (Sec. 5.2.2) only says "a low pass filter"; type and time constants
    are not given.] Pass tau_act = tau_deact for a single time constant.
    """
    return (u - a) / ca.if_else(u > a, tau_act, tau_deact)


__all__ = [
    "A_F_DEFAULT", "F_ECC_DEFAULT", "MAX_CONTRACTION_VELOCITY_DEFAULT", "DAMPING_DEFAULT",
    "TAU_ACT_DEFAULT", "TAU_DEACT_DEFAULT", "SplineCurve", "TENDON_CURVE", "ACTIVE_FL_CURVE",
    "PASSIVE_FL_CURVE", "tendon_force_strain", "active_force_length", "passive_force_length",
    "force_velocity_alpha_beta", "force_velocity", "tendon_force", "equilibrium_residual",
    "fiber_velocity", "static_passive_fiber_length", "static_passive_force", "activation_rate",
]
