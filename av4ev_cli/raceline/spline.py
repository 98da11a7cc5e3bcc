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
