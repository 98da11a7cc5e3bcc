"""Cubic interpolating splines through evenly parametrised nodes, as sparse linear maps.

Nodes ``x_0 .. x_(N-1)`` are one parameter step ``h`` apart (metres of centre
line); the spline through them is periodic when closed and has natural ends
(``x'' = 0``) when open. It is written with its uniform cubic B-spline control
points ``c_i``, one per node (:class:`BSplineMaps`)::

    x_i   = (c_(i-1) + 4 c_i + c_(i+1)) / 6
    x'_i  = (c_(i+1) - c_(i-1)) / (2 h)
    x''_i = (c_(i-1) - 2 c_i + c_(i+1)) / h^2

so node values and both derivatives are banded maps of ``c`` (three entries a
row); the control points of given nodes come from one cyclic tridiagonal solve.
Nothing dense N x N is ever formed.

The curvature reported and used for the speed profile is :func:`node_curvature`:
the spline's at the nodes, limited by the circles through neighbouring nodes so
it does not ring where the curvature jumps (a straight meeting an arc).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from av4ev_cli.polyline import loop


def _cyc(n: int, offsets: tuple[int, ...], values: tuple[float, ...]) -> sp.csr_matrix:
    """Cyclic banded matrix with ``values[k]`` on (wrapped) diagonal ``offsets[k]``."""
    rows = np.tile(np.arange(n), len(offsets))
    cols = np.concatenate([(np.arange(n) + o) % n for o in offsets])
    vals = np.repeat(np.asarray(values, dtype=float), n)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


@dataclass(frozen=True)
class BSplineMaps:
    """Sparse maps of an N-node spline with parameter step ``h_m``, from its control points ``c``.

    Node values ``S @ c``, first derivatives ``D1 @ c``, second derivatives
    ``D2 @ c`` (the formulas in the module docstring). Closed: indices wrap.
    Open: the natural ends come from the ghost points ``c_(-1) = 2 c_0 - c_1``
    and ``c_N = 2 c_(N-1) - c_(N-2)``, so ``x_0 = c_0`` and ``x''_0 = 0``.
    """

    n: int
    h_m: float
    closed: bool
    S: sp.csr_matrix
    D1: sp.csr_matrix
    D2: sp.csr_matrix

    def control_points(self, xy_m: np.ndarray) -> np.ndarray:
        """Control points (N, 2) of the spline through the nodes ``xy_m``."""
        return _s_lu(self.n, self.closed).solve(np.ascontiguousarray(xy_m, dtype=float))


@lru_cache(maxsize=16)
def _s_lu(n: int, closed: bool):
    return splu(bspline_maps(n, 1.0, closed).S.tocsc())


@lru_cache(maxsize=16)
def bspline_maps(n: int, h_m: float, closed: bool) -> BSplineMaps:
    """Build (and cache) the control-point maps for N nodes, step ``h_m``."""
    if n < 4:
        raise ValueError("a spline needs at least 4 nodes")
    h = float(h_m)
    if closed:
        S = _cyc(n, (-1, 0, 1), (1 / 6, 4 / 6, 1 / 6))
        D1 = _cyc(n, (-1, 1), (-1 / (2 * h), 1 / (2 * h)))
        D2 = _cyc(n, (-1, 0, 1), (1 / h**2, -2 / h**2, 1 / h**2))
    else:
        S = sp.diags([np.full(n - 1, 1 / 6), np.full(n, 4 / 6), np.full(n - 1, 1 / 6)], [-1, 0, 1]).tolil()
        D1 = sp.diags([np.full(n - 1, -1 / (2 * h)), np.full(n - 1, 1 / (2 * h))], [-1, 1]).tolil()
        D2 = sp.diags([np.full(n - 1, 1 / h**2), np.full(n, -2 / h**2), np.full(n - 1, 1 / h**2)], [-1, 0, 1]).tolil()
        for row, (a, b) in ((0, (0, 1)), (n - 1, (n - 1, n - 2))):  # ghost point eliminated
            S[row, :] = 0
            S[row, a] = 1.0
            D1[row, :] = 0
            D1[row, a], D1[row, b] = (-1 / h, 1 / h) if row == 0 else (1 / h, -1 / h)
            D2[row, :] = 0
    return BSplineMaps(n, h, closed, S.tocsr(), D1.tocsr(), D2.tocsr())


def spline_derivatives(xy_m: np.ndarray, h_m: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives (N, 2) at the nodes of the spline through ``xy_m``."""
    maps = bspline_maps(len(xy_m), float(h_m), closed)
    c = maps.control_points(xy_m)
    return maps.D1 @ c, maps.D2 @ c


def curvature(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Signed curvature (1/m, positive turning left) from first and second derivatives (N, 2)."""
    q = d1[:, 0] ** 2 + d1[:, 1] ** 2
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / q**1.5


# --- node curvature for the speed profile and the reported metrics -----------------------------------------------

JUMP_FLATNESS_RATIO = 30.0  # a jump must be this many times the wiggle of the curvature on both sides
JUMP_TURN_TOL = 0.25  # slack (fraction of the jump) on where the turn of the straddled segment puts it
JUMP_MIN_RADPM = 1e-6  # smaller jumps in curvature (1/m) are rounding, not geometry


def _at(a: np.ndarray, k: int, closed: bool) -> np.ndarray:
    """``a[i + k]`` for every i: wrapped when closed, NaN past the ends when open."""
    if closed:
        return np.roll(a, -k, axis=0)
    out = np.full(a.shape, np.nan)
    n = len(a)
    if abs(k) < n:
        if k >= 0:
            out[: n - k] = a[k:]
        else:
            out[-k:] = a[: n + k]
    return out


def three_point_curvature(xy_m: np.ndarray, closed: bool) -> np.ndarray:
    """Signed curvature (1/m, + left) of the circle through each node and its two neighbours (N,).

    Exact on circles and straight lines, second order on smooth curves; NaN at
    the two end nodes of an open line.
    """
    xy = np.asarray(xy_m, dtype=float)
    prev, nxt = _at(xy, -1, closed), _at(xy, 1, closed)
    a, b, c = xy - prev, nxt - xy, nxt - prev
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return 2.0 * cross / (np.hypot(a[:, 0], a[:, 1]) * np.hypot(b[:, 0], b[:, 1]) * np.hypot(c[:, 0], c[:, 1]))


@dataclass(frozen=True)
class Jumps:
    """Jumps in curvature inside segments of a polyline (segment i runs from node i to i+1)."""

    seg: np.ndarray  # (J,) segment indices
    kappa_left_radpm: np.ndarray  # (J,) curvature before the jump: circle through nodes i-2, i-1, i
    kappa_right_radpm: np.ndarray  # (J,) after it: circle through nodes i+1, i+2, i+3
    yaw_left_rad: np.ndarray  # (J,) heading at node i on the circle before
    yaw_right_rad: np.ndarray  # (J,) heading at node i+1 on the circle after
    frac: np.ndarray  # (J,) where the jump lies: fraction of the segment (chord) from node i, 0..1


def curvature_jumps(xy_m: np.ndarray, closed: bool) -> Jumps:
    """Segments across which the curvature of a polyline jumps between two flat stretches.

    The two three-point circles that straddle segment i (centred on nodes i and
    i+1) are mixed; the one-sided circles (centred on i-1 and i+2) are clean.
    A jump: the clean circles differ ``JUMP_FLATNESS_RATIO`` times more than any
    two consecutive circles among the three on each side (centred on i-3..i-1
    and i+2..i+4), and the turn of the segment between their tangents puts the
    jump inside it (else it is a kink, not a jump). Of two neighbouring
    candidates (a jump close to a node) the flatter one is kept.
    """
    xy = np.asarray(xy_m, dtype=float)
    n = len(xy)
    seg = np.diff(loop(xy, closed), axis=0)
    ds = np.hypot(seg[:, 0], seg[:, 1])
    ns = len(ds)
    empty = np.zeros(0)
    none = Jumps(np.zeros(0, dtype=int), empty, empty, empty, empty, empty)
    if n < 8:
        return none
    c = three_point_curvature(xy, closed)
    c_left, c_right = _at(c, -1, closed)[:ns], _at(c, 2, closed)[:ns]
    wiggle = np.maximum.reduce([np.abs(_at(c, a, closed) - _at(c, a - 1, closed))[:ns] for a in (-1, -2, 4, 3)])
    jump = np.abs(c_right - c_left)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.where((jump > JUMP_FLATNESS_RATIO * wiggle) & (jump > JUMP_MIN_RADPM),
                         jump / (wiggle + 1e-12 * jump), -1.0)
    score = np.nan_to_num(score, nan=-1.0)
    prev_score = np.roll(score, 1) if closed else np.r_[-1.0, score[:-1]]
    next_score = np.roll(score, -1) if closed else np.r_[score[1:], -1.0]
    g = np.flatnonzero((score > 0) & (score > prev_score) & (score >= next_score))
    if g.size == 0:
        return none
    head = np.arctan2(seg[:, 1], seg[:, 0])
    ds_prev, ds_next = _at(ds, -1, closed)[g], _at(ds, 1, closed)[g]
    yaw_left = _at(head, -1, closed)[g] + np.arcsin(np.clip(c_left[g] * ds_prev / 2, -1, 1))
    yaw_right = _at(head, 1, closed)[g] - np.arcsin(np.clip(c_right[g] * ds_next / 2, -1, 1))
    turn = np.angle(np.exp(1j * (yaw_right - yaw_left)))
    frac = (turn / ds[g] - c_right[g]) / (c_left[g] - c_right[g])  # |c_left - c_right| = jump > 0 here
    ok = (frac >= -JUMP_TURN_TOL) & (frac <= 1 + JUMP_TURN_TOL)
    g = g[ok]
    return Jumps(g, c_left[g], c_right[g], yaw_left[ok], yaw_right[ok], np.clip(frac[ok], 0.0, 1.0))


def node_curvature(xy_m: np.ndarray, spline_kappa_radpm: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Curvature at the nodes (1/m, + left) without spline ringing, and where each segment's jump lies.

    * Limiter: the spline's curvature is clipped to the range of the three-point
      circles at the node and its two neighbours; a node whose circle is a local
      extremum may exceed that range by as much as its circle exceeds the
      neighbours' (smooth apexes keep the spline's value, overshoot next to a
      jump in curvature does not survive). Circles come out exact.
    * Jumps (:func:`curvature_jumps`): the two nodes of a segment across which
      the curvature jumps take the one-sided circles, each its own side's.

    Returns ``kappa`` (N,) and ``split`` (segments,): the fraction of segment i
    (node i to i+1) that has node i's curvature, where the jump lies, 0.5
    elsewhere (the speed profile's Heun rule).
    """
    xy = np.asarray(xy_m, dtype=float)
    n = len(xy)
    jumps = curvature_jumps(xy, closed)
    c = three_point_curvature(xy, closed)
    c[jumps.seg] = jumps.kappa_left_radpm  # the circles straddling a jump are mixed: each side's clean one
    c[(jumps.seg + 1) % n] = jumps.kappa_right_radpm
    cm, cp = _at(c, -1, closed), _at(c, 1, closed)
    lo = np.fmin(np.fmin(cm, c), cp)
    hi = np.fmax(np.fmax(cm, c), cp)
    nb_hi, nb_lo = np.maximum(cm, cp), np.minimum(cm, cp)  # NaN next to an open end: not widened there
    with np.errstate(invalid="ignore"):
        hi = np.where(c > nb_hi, 2 * c - nb_hi, hi)
        lo = np.where(c < nb_lo, 2 * c - nb_lo, lo)
    kappa = np.clip(spline_kappa_radpm, lo, hi)
    kappa = np.where(np.isnan(lo), spline_kappa_radpm, kappa)
    kappa[jumps.seg] = jumps.kappa_left_radpm
    kappa[(jumps.seg + 1) % n] = jumps.kappa_right_radpm
    split = np.full(n if closed else n - 1, 0.5)
    split[jumps.seg] = jumps.frac
    return kappa, split


# --- a cubic spline through (or near) points at uneven parameter values: the centre line's fit ----------------

SMOOTH_REL_TOL = 1e-3  # the smoothing spline's residual sum of squares meets its target within this fraction
SMOOTH_MAX_EVALS = 80


@dataclass(frozen=True)
class ParamSpline:
    """Cubic spline ``f(u)`` (D columns) by its knots ``u``, values ``y`` and second derivatives ``m`` there.

    Closed: ``y[-1] == y[0]`` and the spline is periodic, period ``u[-1] - u[0]``.
    """

    u: np.ndarray  # (K,) increasing knots (chord length of the input, metres)
    y: np.ndarray  # (K, D)
    m: np.ndarray  # (K, D)
    closed: bool

    def __call__(self, uq: np.ndarray, der: int = 0) -> np.ndarray:
        """Values (der 0) or first derivatives (der 1) at ``uq`` (Q,), shape (Q, D)."""
        u, y, m = self.u, self.y, self.m
        uq = np.asarray(uq, dtype=float)
        if self.closed:
            uq = u[0] + np.mod(uq - u[0], u[-1] - u[0])
        i = np.clip(np.searchsorted(u, uq, side="right") - 1, 0, len(u) - 2)
        h = (u[i + 1] - u[i])[:, None]
        b = ((uq - u[i])[:, None]) / h
        a = 1.0 - b
        if der == 0:
            return a * y[i] + b * y[i + 1] + ((a**3 - a) * m[i] + (b**3 - b) * m[i + 1]) * h**2 / 6.0
        if der == 1:
            return (y[i + 1] - y[i]) / h + ((1.0 - 3.0 * a**2) * m[i] + (3.0 * b**2 - 1.0) * m[i + 1]) * h / 6.0
        raise ValueError("der must be 0 or 1")


def _qr_maps(h: np.ndarray, closed: bool) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Green and Silverman's Q (K x J) and R (J x J) for knot gaps ``h``: ``R gamma = Q^T y`` interpolates.

    Closed: J = K = the distinct knots, indices wrap. Open: J = K - 2 interior knots (natural ends).
    """
    if closed:
        k = len(h)
        hm, hi = np.roll(h, 1), h  # gap before and after knot j
        j = np.arange(k)
        q = sp.csr_matrix((np.concatenate([1 / hm, -1 / hm - 1 / hi, 1 / hi]),
                           (np.concatenate([(j - 1) % k, j, (j + 1) % k]), np.tile(j, 3))), shape=(k, k))
        r = sp.csr_matrix((np.concatenate([(hm + hi) / 3, hi / 6, hi / 6]),
                           (np.concatenate([j, j, (j + 1) % k]), np.concatenate([j, (j + 1) % k, j]))), shape=(k, k))
        return q, r
    k = len(h) + 1
    j = np.arange(1, k - 1)  # interior knots
    col = j - 1
    hm, hi = h[j - 1], h[j]
    q = sp.csr_matrix((np.concatenate([1 / hm, -1 / hm - 1 / hi, 1 / hi]),
                       (np.concatenate([j - 1, j, j + 1]), np.tile(col, 3))), shape=(k, k - 2))
    off = h[1:-1] / 6
    r = sp.diags([off, (hm + hi) / 3, off], [-1, 0, 1], shape=(k - 2, k - 2), format="csr")
    return q, r


def _not_a_knot_m(u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Second derivatives (K, D) at the knots of the open interpolating spline with not-a-knot ends."""
    h = np.diff(u)
    k = len(u)
    q, r = _qr_maps(h, False)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    rc = r.tocoo()  # interior rows 1..K-2 in the unknowns m_1..m_(K-2), plus their natural-end terms
    rows.append(rc.row + 1)
    cols.append(rc.col + 1)
    vals.append(rc.data)
    rows.append(np.array([1, k - 2]))
    cols.append(np.array([0, k - 1]))
    vals.append(np.array([h[0] / 6, h[-1] / 6]))
    # third derivative continuous at knots 1 and K-2
    rows.append(np.array([0, 0, 0, k - 1, k - 1, k - 1]))
    cols.append(np.array([0, 1, 2, k - 3, k - 2, k - 1]))
    vals.append(np.array([h[1], -(h[0] + h[1]), h[0], h[-1], -(h[-2] + h[-1]), h[-2]]))
    a = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(k, k))
    rhs = np.zeros_like(y)
    rhs[1:-1] = q.T @ y
    return splu(a).solve(np.ascontiguousarray(rhs))


def fit_param_spline(u: np.ndarray, y: np.ndarray, closed: bool, s: float = 0.0) -> ParamSpline:
    """Cubic spline through (``s`` = 0) or near the points ``y`` (K, D) at knots ``u`` (K,).

    Interpolating: periodic when closed (``y[-1] == y[0]``), not-a-knot ends when open
    (the splines FITPACK's ``splprep(s=0)`` makes). Smoothing (``s`` > 0): Reinsch's
    spline, the smoothest (least ``integral f''^2``) with a residual sum of squares of
    ``s`` over all columns, knots at every point (natural ends when open).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    h = np.diff(u)
    if s <= 0.0:
        if not closed:
            return ParamSpline(u, y, _not_a_knot_m(u, y), False)
        q, r = _qr_maps(h, True)
        g = splu(r.tocsc()).solve(np.ascontiguousarray(q.T @ y[:-1]))
        return ParamSpline(u, y, np.vstack([g, g[:1]]), True)
    yy = y[:-1] if closed else y
    q, r = _qr_maps(h, closed)
    qty = q.T @ yy
    qtq = (q.T @ q).tocsc()
    rc = r.tocsc()

    def fit(alpha: float) -> tuple[float, np.ndarray, np.ndarray]:
        gamma = splu((rc + alpha * qtq).tocsc()).solve(np.ascontiguousarray(qty))
        resid = alpha * (q @ gamma)
        return float(np.sum(resid**2)), yy - resid, gamma

    target = float(s)
    lo_a, hi_a = None, None
    log_a = 3.0 * math.log(float(np.mean(h)))
    rss, g, gamma = fit(math.exp(log_a))
    for _ in range(SMOOTH_MAX_EVALS):
        if abs(rss - target) <= SMOOTH_REL_TOL * target:
            break
        if rss < target:
            lo_a = log_a
        else:
            hi_a = log_a
        if lo_a is not None and hi_a is not None:
            log_a = 0.5 * (lo_a + hi_a)
        else:  # bracket the target first (the residual grows with alpha)
            log_a += 2.0 if hi_a is None else -2.0
        rss, g, gamma = fit(math.exp(log_a))
    if closed:
        return ParamSpline(u, np.vstack([g, g[:1]]), np.vstack([gamma, gamma[:1]]), True)
    zero = np.zeros((1, y.shape[1]))
    return ParamSpline(u, g, np.vstack([zero, gamma, zero]), False)
