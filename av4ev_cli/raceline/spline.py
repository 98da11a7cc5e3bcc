"""Cubic interpolating splines through evenly parametrised nodes, as sparse linear maps.

Nodes ``x_0 .. x_(N-1)`` are one parameter step ``h`` apart (metres of centre
line). With ``M_i = x''(t_i)`` the spline's second derivatives at the nodes:

* second-derivative system (every interior or, when closed, every node)::

      (h^2/6) (M_(i-1) + 4 M_i + M_(i+1)) = x_(i-1) - 2 x_i + x_(i+1)

  cyclic tridiagonal when closed; natural ends (``M = 0``) when open;
* first derivative at node ``i`` (start of segment ``i``)::

      x'_i = (x_(i+1) - x_i)/h - h (2 M_i + M_(i+1))/6

  and, for the last node of an open spline, from the end of the last segment.

Everything is a ``scipy.sparse`` matrix with a few entries a row; nothing dense
N x N is ever formed.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu


@dataclass(frozen=True)
class SplineMaps:
    """Sparse maps of an N-node spline with parameter step ``h_m``.

    ``T @ M = D @ x`` ties second derivatives ``M`` to node values ``x``;
    first derivatives are ``F1x @ x + F1m @ M``.
    """

    n: int
    h_m: float
    closed: bool
    T: sp.csc_matrix  # (N, N) (h^2/6)(1, 4, 1); identity rows at open ends
    D: sp.csc_matrix  # (N, N) second difference (1, -2, 1); zero rows at open ends
    F1x: sp.csc_matrix  # (N, N) first-derivative map, node values part
    F1m: sp.csc_matrix  # (N, N) first-derivative map, second-derivative part


def _cyc(n: int, offsets: tuple[int, ...], values: tuple[float, ...]) -> sp.csc_matrix:
    """Cyclic banded matrix with ``values[k]`` on (wrapped) diagonal ``offsets[k]``."""
    rows = np.tile(np.arange(n), len(offsets))
    cols = np.concatenate([(np.arange(n) + o) % n for o in offsets])
    vals = np.repeat(np.asarray(values, dtype=float), n)
    return sp.csc_matrix((vals, (rows, cols)), shape=(n, n))


@lru_cache(maxsize=16)
def spline_maps(n: int, h_m: float, closed: bool) -> SplineMaps:
    """Build (and cache) the sparse spline maps for N nodes, step ``h_m``."""
    if n < 4:
        raise ValueError("a spline needs at least 4 nodes")
    h = float(h_m)
    if closed:
        T = _cyc(n, (-1, 0, 1), (h * h / 6, 4 * h * h / 6, h * h / 6))
        D = _cyc(n, (-1, 0, 1), (1.0, -2.0, 1.0))
        F1x = _cyc(n, (0, 1), (-1 / h, 1 / h))
        F1m = _cyc(n, (0, 1), (-2 * h / 6, -h / 6))
    else:
        inner = np.zeros(n)
        inner[1:-1] = 1.0
        T = sp.diags([h * h / 6 * inner[1:], 4 * h * h / 6 * inner + (1 - inner), h * h / 6 * inner[:-1]],
                     [-1, 0, 1], format="csc")
        D = sp.diags([inner[1:], -2 * inner, inner[:-1]], [-1, 0, 1], format="csc")
        # nodes 0..N-2: start of their segment; node N-1: end of the last segment
        d0 = np.full(n, -1 / h)
        d0[-1] = 1 / h
        up = np.full(n - 1, 1 / h)
        lo = np.zeros(n - 1)
        lo[-1] = -1 / h
        F1x = sp.diags([lo, d0, up], [-1, 0, 1], format="csc")
        m0 = np.full(n, -2 * h / 6)
        m0[-1] = 2 * h / 6
        mup = np.full(n - 1, -h / 6)
        mlo = np.zeros(n - 1)
        mlo[-1] = h / 6
        F1m = sp.diags([mlo, m0, mup], [-1, 0, 1], format="csc")
    return SplineMaps(n, h, closed, T.tocsc(), D.tocsc(), F1x.tocsc(), F1m.tocsc())


def spline_derivatives(xy_m: np.ndarray, h_m: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives (N, 2) at the nodes of the spline through ``xy_m``."""
    maps = spline_maps(len(xy_m), float(h_m), closed)
    m2 = splu(maps.T).solve(np.ascontiguousarray(maps.D @ xy_m))
    d1 = maps.F1x @ xy_m + maps.F1m @ m2
    return d1, m2


def curvature(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Signed curvature (1/m, positive turning left) from first and second derivatives (N, 2)."""
    q = d1[:, 0] ** 2 + d1[:, 1] ** 2
    return (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / q**1.5


@dataclass(frozen=True)
class BSplineMaps:
    """The same spline written with its uniform cubic B-spline control points ``c`` (one per node).

    Node values ``S @ c``, first derivatives ``D1 @ c`` and second derivatives
    ``D2 @ c`` at the nodes are all explicit and banded (three entries a row):

    * ``x_i = (c_(i-1) + 4 c_i + c_(i+1)) / 6``
    * ``x'_i = (c_(i+1) - c_(i-1)) / (2 h)``
    * ``x''_i = (c_(i-1) - 2 c_i + c_(i+1)) / h^2``

    Closed: indices wrap. Open: the natural ends (``x'' = 0``) come from the
    ghost points ``c_(-1) = 2 c_0 - c_1`` and ``c_N = 2 c_(N-1) - c_(N-2)``.
    This is the interpolating spline of :func:`spline_maps`, parametrised so
    that no banded system has to be inverted.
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
