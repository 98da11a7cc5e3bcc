"""Linear systems with a banded sparsity pattern that may wrap around (closed tracks).

The race-line KKT matrix, with its unknowns ordered node by node, is banded
with a bandwidth of a few entries; on a closed track a few entries also join
the first and last nodes. :class:`BandPattern` fixes the pattern once; each
factorisation then costs O(n): LAPACK's band LU (``dgbtrf``, partial
pivoting) on the band, and a Woodbury correction of rank r for the
wrap-around corner entries (r = 10 for the race line: the first and last
two nodes).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack


class BandPattern:
    """Where the entries (rows, cols) of an n x n matrix go: LAPACK band storage, or the corner block.

    Entries with ``|row - col| > n / 2`` are the wrap-around ones.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, n: int) -> None:
        self.n = n
        d = cols - rows
        band = np.abs(d) <= n // 2
        self.kl = int(max(0, -d[band].min()))
        self.ku = int(max(0, d[band].max()))
        self.shape = (2 * self.kl + self.ku + 1, n)
        self.corner = np.unique(np.concatenate([rows[~band], cols[~band]]))

    def place(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For entries of the pattern: (band entry mask, their flat band-storage index, corner row, corner col)."""
        d = cols - rows
        band = np.abs(d) <= self.n // 2
        lin = (self.kl + self.ku + rows[band] - cols[band]) * self.n + cols[band]
        pos = np.searchsorted(self.corner, rows[~band]), np.searchsorted(self.corner, cols[~band])
        return band, lin, pos[0], pos[1]

    def summing(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix, np.ndarray, np.ndarray,
                                                                      np.ndarray]:
        """Coalesce band entries (duplicates summed): (unique flat indices, sum matrix, band mask, corner row, col).

        ``sum_matrix @ values[band]`` gives the values at the unique indices.
        """
        band, lin, cr, cc = self.place(rows, cols)
        uniq, inv = np.unique(lin, return_inverse=True)
        m = sp.csr_matrix((np.ones(lin.size), (inv, np.arange(lin.size))), shape=(uniq.size, lin.size))
        return uniq, m, band, cr, cc

    def factor(self, ab: np.ndarray, corner: np.ndarray | None) -> BandedFactor:
        """Factor the matrix given by its band storage ``ab`` and its corner block (r x r, or None).

        ``ab`` is overwritten. LinAlgError if the band part is singular.
        """
        lu, piv, info = lapack.dgbtrf(ab, self.kl, self.ku, overwrite_ab=True)
        if info != 0:
            raise np.linalg.LinAlgError(f"band LU: zero pivot at {info}")
        return BandedFactor(self, lu, piv, corner)


class BandedFactor:
    """The factored matrix: ``solve(rhs)`` in O(n) per right-hand side."""

    def __init__(self, pat: BandPattern, lu: np.ndarray, piv: np.ndarray, corner: np.ndarray | None) -> None:
        self._pat, self._lu, self._piv = pat, lu, piv
        self._woodbury = None
        c = pat.corner
        if c.size and corner is not None:
            u = np.zeros((pat.n, c.size), order="F")
            u[c, np.arange(c.size)] = 1.0
            z = self._band_solve(u)  # K_band^-1 U
            cap = np.eye(c.size) + corner @ z[c, :]
            self._woodbury = (z, corner, np.linalg.inv(cap))

    def _band_solve(self, rhs: np.ndarray) -> np.ndarray:
        x, info = lapack.dgbtrs(self._lu, self._pat.kl, self._pat.ku, rhs, self._piv)
        if info != 0:
            raise np.linalg.LinAlgError("band solve failed")
        return x

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Solution of K x = rhs."""
        x = self._band_solve(rhs)
        if self._woodbury is not None:  # (A + U M U^T)^-1 = A^-1 - A^-1 U (I + M U^T A^-1 U)^-1 M U^T A^-1
            z, m, cap_inv = self._woodbury
            x = x - z @ (cap_inv @ (m @ x[self._pat.corner]))
        return x
