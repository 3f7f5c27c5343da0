"""Key-point cubic splines of thesis 6.3.1, (6.12)-(6.19), and their arc length (6.21).

A path in the (theta_a, theta_s) plane is given by N+1 key points p_0..p_N (rows of an (N+1) x 2
matrix). The breakpoints lambda_j are the cumulative Euclidean distances between adjacent key
points, normalised by the total (lambda_0 = 0, lambda_N = 1). Each segment is a cubic Hermite curve
whose end tangents are the overall chord slope and whose interior key-point tangents are the slope
of the line joining the two neighbours (6.18)/(6.19), so the curve is C1.

Everything here is written once with CasADi operations on the key points, so the same code gives
numbers (numpy / DM input) and exact derivatives (SX / MX input) inside an NLP.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from anklecore.errors import AnkleRehabError

# Keeps sqrt differentiable when two key points coincide or the path stops; far below any
# distance that matters (1e-9 rad).
_EPS2 = 1e-18


def _as_matrix(P):
    """Key points as a casadi matrix (numeric input becomes DM)."""
    if isinstance(P, (ca.SX, ca.MX, ca.DM)):
        M = P
    else:
        M = ca.DM(np.asarray(P, dtype=float))
    if M.shape[1] != 2 or M.shape[0] < 2:
        raise AnkleRehabError(f"key points: expected an (N+1) x 2 array with N >= 1, got shape {M.shape}")
    return M


def breakpoints(P):
    """lambda_0..lambda_N: normalised cumulative key-point distance (6.3.1). Returns (N+1) x 1."""
    P = _as_matrix(P)
    n = P.shape[0] - 1
    d = [ca.sqrt(ca.sumsqr(P[j + 1, :] - P[j, :]) + _EPS2) for j in range(n)]
    total = sum(d[1:], d[0])
    lam = [0 * total]
    acc = 0
    for j in range(n - 1):
        acc = acc + d[j]
        lam.append(acc / total)
    lam.append(0 * total + 1)
    return ca.vertcat(*lam)


def tangents(P, lam=None):
    """dθ/dλ at every key point, (N+1) x 2: the chord slope at both ends, the neighbour slope
    (p_{j+1} - p_{j-1}) / (λ_{j+1} - λ_{j-1}) inside ((6.18), (6.19))."""
    P = _as_matrix(P)
    lam = breakpoints(P) if lam is None else lam
    n = P.shape[0] - 1
    chord = (P[n, :] - P[0, :]) / (lam[n] - lam[0])
    rows = [chord]
    for j in range(1, n):
        rows.append((P[j + 1, :] - P[j - 1, :]) / (lam[j + 1] - lam[j - 1]))
    rows.append(chord)
    return ca.vertcat(*rows)


@dataclass(frozen=True)
class SplineParts:
    """The pieces of the spline as expressions: breakpoints, tangents, and per segment the local
    Hermite data (start point, end point, start/end tangent, segment width in λ)."""

    keypoints: object
    lam: object
    tangents: object

    @property
    def n_segments(self) -> int:
        return self.keypoints.shape[0] - 1


def parts(P) -> SplineParts:
    P = _as_matrix(P)
    lam = breakpoints(P)
    return SplineParts(P, lam, tangents(P, lam))


def _hermite_rows(sp: SplineParts, j: int, t):
    """Positions and dθ/dλ on segment j at many local parameters ``t`` (a 1-D array in [0, 1]):
    two len(t) x 2 matrices, each one product of the numeric Hermite basis with the segment's
    data (two casadi operations for all points instead of ~20 per point: building the NLP's
    quadrature no longer dominates its set-up)."""
    t = np.asarray(t, dtype=float).reshape(-1, 1)
    t2, t3 = t * t, t * t * t
    basis = np.hstack([2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2])
    basis_d = np.hstack([6 * t2 - 6 * t, 3 * t2 - 4 * t + 1, -6 * t2 + 6 * t, 3 * t2 - 2 * t])
    h = sp.lam[j] - sp.lam[j - 1]
    data = ca.vertcat(sp.keypoints[j - 1, :], h * sp.tangents[j - 1, :], sp.keypoints[j, :], h * sp.tangents[j, :])
    return ca.mtimes(ca.DM(basis), data), ca.mtimes(ca.DM(basis_d), data) / h


def _speed(d):
    """|dθ/dλ| of every row of d (n x 2), kept differentiable at 0."""
    return ca.sqrt(ca.sum2(d * d) + _EPS2)


def coefficients(P):
    """c_ij0..c_ij3 of (6.15) in the global λ, one 4 x 2 matrix per segment (rows: power 0..3)."""
    sp = parts(P)
    out = []
    for j in range(1, sp.n_segments + 1):
        p0, p1 = sp.keypoints[j - 1, :], sp.keypoints[j, :]
        m0, m1 = sp.tangents[j - 1, :], sp.tangents[j, :]
        ls = sp.lam[j - 1]
        h = sp.lam[j] - ls
        a0, a1 = p0, m0
        a2 = (3 * (p1 - p0) / h - 2 * m0 - m1) / h
        a3 = (m0 + m1 - 2 * (p1 - p0) / h) / (h * h)
        # expand sum a_k (λ - ls)^k into powers of λ
        c0 = a0 - a1 * ls + a2 * ls**2 - a3 * ls**3
        c1 = a1 - 2 * a2 * ls + 3 * a3 * ls**2
        c2 = a2 - 3 * a3 * ls
        c3 = a3
        out.append(ca.vertcat(c0, c1, c2, c3))
    return out


def sample(P, n_per_segment: int):
    """Points along the spline at uniform local parameter in every segment, including both ends:
    returns (positions K x 2, dθ/dλ K x 2, λ K x 1) with K = N * n_per_segment + 1."""
    sp = parts(P)
    pos, der, lam = [], [], []
    for j in range(1, sp.n_segments + 1):
        h = sp.lam[j] - sp.lam[j - 1]
        t = np.arange(n_per_segment + (1 if j == sp.n_segments else 0)) / n_per_segment
        x, dx = _hermite_rows(sp, j, t)
        pos.append(x)
        der.append(dx)
        lam.append(sp.lam[j - 1] + ca.DM(t) * h)
    return ca.vertcat(*pos), ca.vertcat(*der), ca.vertcat(*lam)


# Gauss-Legendre nodes and weights on [0, 1]
def _gauss01(n: int):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


def arc_length_grid(P, n_sub: int = 16, n_gauss: int = 4):
    """Cumulative arc length γ (6.21) on a fine grid: every segment split into n_sub equal pieces
    of local parameter, each integrated by n_gauss-point Gauss-Legendre. Returns (γ at the
    K = N*n_sub+1 grid points, positions at the grid points K x 2)."""
    sp = parts(P)
    tg, wg = _gauss01(n_gauss)
    i = np.arange(n_sub)
    gam = [ca.DM.zeros(1, 1)]
    pos = []
    acc = 0
    for j in range(1, sp.n_segments + 1):
        h = sp.lam[j] - sp.lam[j - 1]
        pos.append(_hermite_rows(sp, j, i / n_sub)[0])
        _, d = _hermite_rows(sp, j, ((i[:, None] + tg[None, :]) / n_sub).ravel())  # sub-interval major
        # Gauss sums per sub-interval (casadi reshapes column-major: one column per sub-interval);
        # dλ = h dt, and the sub-interval has width 1/n_sub in t
        pieces = ca.mtimes(ca.reshape(_speed(d), n_gauss, n_sub).T, ca.DM(wg)) * h / n_sub
        gam.append(acc + ca.cumsum(pieces))
        acc = acc + ca.sum1(pieces)
    pos.append(_hermite_rows(sp, sp.n_segments, [1.0])[0])
    return ca.vertcat(*gam), ca.vertcat(*pos)


def arc_length(P, n_sub: int = 16, n_gauss: int = 4):
    """Total path length ∫ |dθ/dλ| dλ (6.21) in the units of the key points (radians)."""
    gam, _ = arc_length_grid(P, n_sub, n_gauss)
    return gam[gam.shape[0] - 1]


def uniform_length_points(P, n_points: int, n_sub: int = 16, n_gauss: int = 4):
    """Midpoints of n_points path segments of equal length Δγ (the thesis's discretisation of
    (6.22)): the cumulative length γ is inverted by piecewise-linear interpolation on the fine
    grid, written as a clipped sum so it stays a CasADi expression of the key points.
    Returns (midpoint positions n_points x 2, Δγ)."""
    gam, pos = arc_length_grid(P, n_sub, n_gauss)
    K = gam.shape[0] - 1
    total = gam[K]
    dgam = total / n_points
    targets = (ca.DM(np.arange(n_points) + 0.5)) * dgam  # n_points x 1
    g0 = gam[0:K].T  # 1 x K
    g1 = gam[1 : K + 1].T
    width = g1 - g0 + _EPS2
    # fraction of each grid interval lying below each target, in [0, 1]
    frac = ca.fmin(ca.fmax((ca.repmat(targets, 1, K) - ca.repmat(g0, n_points, 1)) / ca.repmat(width, n_points, 1), 0), 1)
    steps = pos[1 : K + 1, :] - pos[0:K, :]  # K x 2
    mid = ca.repmat(pos[0, :], n_points, 1) + ca.mtimes(frac, steps)
    return mid, dgam


def gauss_points(P, n_sub: int = 6, n_gauss: int = 4):
    """Gauss-Legendre quadrature of a path integral ∫ g(θ) dγ = ∫ g(θ(λ)) |dθ/dλ| dλ (6.22):
    every key segment split into n_sub pieces of local parameter with n_gauss nodes each. Returns
    (node positions M x 2, weights M x 1 including |dθ/dλ| dλ), smooth in the key points."""
    sp = parts(P)
    tg, wg = _gauss01(n_gauss)
    t = ((np.arange(n_sub)[:, None] + tg[None, :]) / n_sub).ravel()  # sub-interval major, node minor
    w_nodes = ca.DM(np.tile(wg, n_sub))
    pos, wts = [], []
    for j in range(1, sp.n_segments + 1):
        h = sp.lam[j] - sp.lam[j - 1]
        x, d = _hermite_rows(sp, j, t)
        pos.append(x)
        wts.append(w_nodes * h / n_sub * _speed(d))
    return ca.vertcat(*pos), ca.vertcat(*wts)


class KeypointSpline:
    """Numeric view of a key-point spline (numpy in, numpy out), for plots, plans and tests."""

    def __init__(self, keypoints):
        P = np.asarray(keypoints, dtype=float)
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 2 or not np.all(np.isfinite(P)):
            raise AnkleRehabError(f"key points: expected a finite (N+1) x 2 array with N >= 1, got shape {P.shape}")
        self.keypoints = P
        sp = parts(P)
        self.lam = np.asarray(sp.lam, dtype=float).ravel()
        self.tangents = np.asarray(sp.tangents, dtype=float)
        self.coefficients = [np.asarray(c, dtype=float) for c in coefficients(P)]

    @property
    def n_segments(self) -> int:
        return self.keypoints.shape[0] - 1

    def _segment(self, lam):
        j = np.searchsorted(self.lam, lam, side="right")
        return np.clip(j, 1, self.n_segments)

    def evaluate(self, lam):
        """θ(λ), shape (len(λ), 2), from the coefficients of (6.15)."""
        lam = np.atleast_1d(np.asarray(lam, dtype=float))
        j = self._segment(lam)
        C = np.stack([self.coefficients[k - 1] for k in j])  # (n, 4, 2)
        powers = np.stack([np.ones_like(lam), lam, lam**2, lam**3], axis=1)  # (n, 4)
        return np.einsum("nk,nki->ni", powers, C)

    def derivative(self, lam):
        """dθ/dλ, shape (len(λ), 2)."""
        lam = np.atleast_1d(np.asarray(lam, dtype=float))
        j = self._segment(lam)
        C = np.stack([self.coefficients[k - 1] for k in j])
        powers = np.stack([np.zeros_like(lam), np.ones_like(lam), 2 * lam, 3 * lam**2], axis=1)
        return np.einsum("nk,nki->ni", powers, C)

    def length_grid(self, n_sub: int = 16, n_gauss: int = 4):
        """(γ, λ) on ``arc_length_grid``'s grid, numerically: the same quadrature of (6.21) on the
        derivative of (6.15) (numpy, vectorised; the symbolic grid costs ~10^4 casadi operations)."""
        tg, wg = _gauss01(n_gauss)
        lam0, h = self.lam[:-1], np.diff(self.lam)
        i = np.arange(n_sub)
        nodes = lam0[:, None, None] + h[:, None, None] * (i[None, :, None] + tg[None, None, :]) / n_sub
        d = self.derivative(nodes.ravel()).reshape(*nodes.shape, 2)
        piece = np.sum(wg * np.sqrt(np.sum(d * d, axis=-1) + _EPS2), axis=-1) * h[:, None] / n_sub
        gam = np.r_[0.0, np.cumsum(piece.ravel())]
        lam = np.r_[(lam0[:, None] + h[:, None] * i[None, :] / n_sub).ravel(), self.lam[-1]]
        return gam, lam

    def length(self, n_sub: int = 16, n_gauss: int = 4) -> float:
        return float(self.length_grid(n_sub, n_gauss)[0][-1])

    def by_length(self, n_points: int, n_sub: int = 64):
        """Points at uniform arc-length spacing including both ends (n_points >= 2), and γ there."""
        gam, lam = self.length_grid(n_sub)
        g = np.linspace(0.0, gam[-1], n_points)
        lam_g = np.interp(g, gam, lam)
        return self.evaluate(lam_g), g


def straight_keypoints(start, end, n_segments: int) -> np.ndarray:
    """Key points evenly spaced on the straight line from start to end (the thesis's initial path)."""
    s = np.linspace(0.0, 1.0, n_segments + 1)[:, None]
    return (1 - s) * np.asarray(start, float)[None, :] + s * np.asarray(end, float)[None, :]
