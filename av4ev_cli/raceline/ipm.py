"""Primal-dual interior-point method for the race line's banded least-squares QP.

Problem (x: n unknowns)::

    minimise   1/2 |J x - k|^2
    subject to E x = 0            (m_e rows)
               lo <= F x <= hi     (m rows)

Mehrotra's predictor-corrector (Nocedal & Wright, *Numerical Optimization*,
2nd ed., sections 14.2 and 16.6), one step length for primal and dual. Each
iteration solves one KKT system ``[[J^T J + F^T S F, E^T], [E, 0]]`` whose
pattern is fixed; the caller orders the unknowns so that it is banded (node
by node), and :mod:`.banded` factors it in O(n). Iteration counts hardly grow
with n (11-32 on the race lines measured), so the whole solve is linear in the
number of nodes, unlike a first-order method such as ADMM on this
ill-conditioned Hessian.

The objective is scaled to 1/2 at the start, so the tolerances are relative.
The iterate with the smallest KKT error is kept; if the method stalls (round-
off, a degenerate optimum) that one is returned, converged if its error is
within ``ACCEPT`` of the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from av4ev_cli.raceline.banded import BandedFactor, BandPattern

MAX_ITER = 80
TOL = 1e-10  # on the residuals, relative to the size of the terms they sum
MU_TOL = 1e-14  # on the mean complementarity, in units of the scaled objective (1/2 at the start)
ACCEPT = 1e3  # a stalled run whose best KKT error is within this factor of the tolerance counts as converged
STALL_ITER = 8  # stop when the KKT error has not improved for this many iterations
STEP_FRACTION = 0.995  # of the way to the boundary
MIN_RESIDUAL = 1e-4  # floor on |J x0 - k| for the scaling (a straight line has zero curvature)


@dataclass
class IPMResult:
    x: np.ndarray
    nu: np.ndarray  # equality multipliers
    z_lo: np.ndarray  # lower-bound multipliers (>= 0)
    z_hi: np.ndarray  # upper-bound multipliers (>= 0)
    iterations: int  # Newton steps taken
    converged: bool


class BoxLSQ:
    """The QP above with its KKT pattern fixed; ``order`` maps KKT unknowns [x; nu] to banded positions."""

    def __init__(self, J: sp.csr_matrix, E: sp.csr_matrix, F: sp.csr_matrix, order: np.ndarray) -> None:
        self.J, self.E, self.F = J.tocsr(), E.tocsr(), F.tocsr()
        n, me = J.shape[1], E.shape[0]
        self.n, self.me, self.m = n, me, F.shape[0]
        self.order = order
        H = (self.J.T @ self.J).tocoo()
        self.H = H.tocsr()
        Ec = self.E.tocoo()
        # F^T diag(s) F as a linear map of s: the entries F_ij F_ik of every row i
        indptr, ind, dat = self.F.indptr, self.F.indices, self.F.data
        counts = np.diff(indptr)
        rr, cc, vv, who = [], [], [], []
        for a in range(int(counts.max())):  # a few passes over all rows at once (every row has ~6 entries)
            for c in range(int(counts.max())):
                rows_i = np.flatnonzero(counts > max(a, c))
                ia, ic = indptr[rows_i] + a, indptr[rows_i] + c
                rr.append(ind[ia])
                cc.append(ind[ic])
                vv.append(dat[ia] * dat[ic])
                who.append(rows_i)
        fr, fc, fv, fwho = (np.concatenate(v) for v in (rr, cc, vv, who))
        base_r = order[np.concatenate([H.row, Ec.row + n, Ec.col])]
        base_c = order[np.concatenate([H.col, Ec.col, Ec.row + n])]
        self._base_v = np.concatenate([H.data, Ec.data, Ec.data])
        self._n_h = H.nnz
        ff_r, ff_c = order[fr], order[fc]
        self.pattern = BandPattern(np.concatenate([base_r, ff_r]), np.concatenate([base_c, ff_c]), n + me)
        self._base_lin, self._base_sum, self._base_band, self._base_cr, self._base_cc = self.pattern.summing(base_r, base_c)
        ff_lin, ff_sum, ff_band, self._ff_cr, self._ff_cc = self.pattern.summing(ff_r, ff_c)
        self._ff_lin = ff_lin
        # sigma -> values at the unique band positions of F^T diag(sigma) F
        self._ff_map = (ff_sum @ sp.csr_matrix((fv[ff_band], (np.arange(ff_band.sum()), fwho[ff_band])),
                                                shape=(int(ff_band.sum()), self.m))).tocsr()
        self._ff_wrap_v, self._ff_wrap_who = fv[~ff_band], fwho[~ff_band]

    def _base(self, h_scale: float) -> tuple[np.ndarray, np.ndarray | None]:
        """Band storage and corner block of [[s^2 H, E^T], [E, 0]]."""
        v = self._base_v.copy()
        v[: self._n_h] *= h_scale
        ab = np.zeros(self.pattern.shape)
        ab.ravel()[self._base_lin] = self._base_sum @ v[self._base_band]
        corner = None
        if self.pattern.corner.size:
            corner = np.zeros((self.pattern.corner.size,) * 2)
            np.add.at(corner, (self._base_cr, self._base_cc), v[~self._base_band])
        return ab, corner

    def _with_sigma(self, ab0: np.ndarray, corner0: np.ndarray | None, sigma: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray | None]:
        ab = ab0.copy()
        ab.ravel()[self._ff_lin] += self._ff_map @ sigma
        corner = None
        if corner0 is not None:
            corner = corner0.copy()
            np.add.at(corner, (self._ff_cr, self._ff_cc), self._ff_wrap_v * sigma[self._ff_wrap_who])
        return ab, corner

    def solve(self, k: np.ndarray, lo: np.ndarray, hi: np.ndarray, x0: np.ndarray, max_iter: int | None = None
              ) -> IPMResult:
        """Minimise from ``x0`` (need not be feasible). Never raises on non-convergence; see ``converged``."""
        max_iter = MAX_ITER if max_iter is None else max_iter
        scale = 1.0 / max(float(np.linalg.norm(self.J @ x0 - k)), MIN_RESIDUAL)  # objective ~1/2 at x0
        ab0, corner0 = self._base(scale**2)
        sp_ = _Scaled(self.H * scale**2, -(self.J.T @ (k * scale)) * scale, lo, hi,
                      1.0 + float(np.abs(np.concatenate([lo, hi])).max()))
        st = self._start(x0, lo, hi)
        best: tuple[float, _Iterate] | None = None
        since_best = 0
        steps = 0
        for steps in range(max_iter + 1):
            res = self._residuals(st, sp_)
            if not np.isfinite(res.err):
                break
            if best is None or res.err < best[0]:
                best, since_best = (res.err, st.copy()), 0
            else:
                since_best += 1
            if res.err <= TOL or since_best >= STALL_ITER or steps == max_iter:
                break
            sig_l, sig_u = st.z_l / st.s_l, st.z_u / st.s_u
            try:
                fac = self.pattern.factor(*self._with_sigma(ab0, corner0, sig_l + sig_u))
            except np.linalg.LinAlgError:
                break
            t, d = self._newton_step(fac, st, res, sig_l, sig_u)
            st.advance(t, d)
        if best is None:
            return IPMResult(st.x, st.nu, st.z_l, st.z_u, steps, False)
        err, b = best
        s2 = scale**2  # multipliers of the unscaled problem
        return IPMResult(b.x, b.nu / s2, b.z_l / s2, b.z_u / s2, steps, bool(err <= ACCEPT * TOL))

    def _start(self, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> _Iterate:
        """``x0`` with slacks pushed strictly inside the box and small multipliers."""
        width = np.maximum(hi - lo, 0.0)
        x = x0.astype(float).copy()
        w = self.F @ x
        push = np.minimum(np.clip(0.05 * width, 1e-4, 0.5), 0.25 * width)
        return _Iterate(x, np.zeros(self.me), np.maximum(w - lo, push), np.maximum(hi - w, push),
                        np.full(self.m, 1e-2), np.full(self.m, 1e-2))

    def _residuals(self, st: _Iterate, sp_: _Scaled) -> _Residuals:
        """KKT residuals of ``st`` and its error (relative to the size of the terms, and the mean complementarity)."""
        w = self.F @ st.x
        hx, enu, fz = sp_.H @ st.x, self.E.T @ st.nu, self.F.T @ (st.z_l - st.z_u)
        r_d = hx + sp_.g + enu - fz
        r_p = self.E @ st.x
        r_sl = w - sp_.lo - st.s_l
        r_su = sp_.hi - w - st.s_u
        mu = float((st.s_l @ st.z_l + st.s_u @ st.z_u) / (2 * self.m))
        d_norm = 1.0 + max(float(np.abs(sp_.g).max()), float(np.abs(hx).max()), float(np.abs(enu).max()),
                           float(np.abs(fz).max()))
        err = max(float(np.abs(r_d).max()) / d_norm,
                  max(float(np.abs(r_p).max()), float(np.abs(r_sl).max()), float(np.abs(r_su).max())) / sp_.p_norm,
                  mu / MU_TOL * TOL)
        return _Residuals(r_d, r_p, r_sl, r_su, mu, err)

    def _newton_step(self, fac: BandedFactor, st: _Iterate, res: _Residuals, sig_l: np.ndarray, sig_u: np.ndarray
                     ) -> tuple[float, _Direction]:
        """Mehrotra's predictor-corrector: the step length and direction."""
        aff = self._direction(fac, st, res, sig_l, sig_u, st.s_l * st.z_l, st.s_u * st.z_u)
        t_aff = min(1.0, aff.max_step(st))
        mu_aff = float(((st.s_l + t_aff * aff.s_l) @ (st.z_l + t_aff * aff.z_l)
                        + (st.s_u + t_aff * aff.s_u) @ (st.z_u + t_aff * aff.z_u)) / (2 * self.m))
        mu = res.mu
        centring = (mu_aff / mu) ** 3 if mu > 0 else 0.0
        d = self._direction(fac, st, res, sig_l, sig_u, st.s_l * st.z_l + aff.s_l * aff.z_l - centring * mu,
                            st.s_u * st.z_u + aff.s_u * aff.z_u - centring * mu)
        return min(1.0, STEP_FRACTION * d.max_step(st)), d

    def _direction(self, fac: BandedFactor, st: _Iterate, res: _Residuals, sig_l: np.ndarray, sig_u: np.ndarray,
                   r_cl: np.ndarray, r_cu: np.ndarray) -> _Direction:
        """Newton direction for the complementarity targets ``r_cl``, ``r_cu`` (one banded solve)."""
        F = self.F
        rhs = -res.r_d - F.T @ (r_cl / st.s_l + sig_l * res.r_sl - r_cu / st.s_u - sig_u * res.r_su)
        ordered = np.empty(self.n + self.me)
        ordered[self.order] = np.concatenate([rhs, -res.r_p])  # unknown i goes to banded position order[i]
        sol = fac.solve(ordered)[self.order]
        dx, dnu = sol[: self.n], sol[self.n :]
        fdx = F @ dx
        ds_l = fdx + res.r_sl
        ds_u = -fdx + res.r_su
        dz_l = -(r_cl + st.z_l * ds_l) / st.s_l
        dz_u = -(r_cu + st.z_u * ds_u) / st.s_u
        return _Direction(dx, dnu, ds_l, ds_u, dz_l, dz_u)


@dataclass
class _Scaled:
    """The objective of one solve, scaled to 1/2 at its start, and its bounds."""

    H: sp.csr_matrix
    g: np.ndarray  # gradient at 0
    lo: np.ndarray
    hi: np.ndarray
    p_norm: float  # size of the primal terms


@dataclass
class _PrimalDual:
    """A point of the interior-point method's space, or a step in it: primal, equality multipliers,
    lower and upper slacks, lower and upper bound multipliers."""

    x: np.ndarray
    nu: np.ndarray
    s_l: np.ndarray
    s_u: np.ndarray
    z_l: np.ndarray
    z_u: np.ndarray


class _Iterate(_PrimalDual):
    """The current point of the interior-point method."""

    def copy(self) -> _Iterate:
        return _Iterate(self.x.copy(), self.nu.copy(), self.s_l.copy(), self.s_u.copy(), self.z_l.copy(),
                        self.z_u.copy())

    def advance(self, t: float, d: _Direction) -> None:
        self.x += t * d.x
        self.nu += t * d.nu
        self.s_l += t * d.s_l
        self.s_u += t * d.s_u
        self.z_l += t * d.z_l
        self.z_u += t * d.z_u


class _Direction(_PrimalDual):
    """A Newton direction from an iterate."""

    def max_step(self, st: _Iterate) -> float:
        """Longest step keeping slacks and multipliers >= 0 (may exceed 1)."""
        t = np.inf
        for v, dv in ((st.s_l, self.s_l), (st.s_u, self.s_u), (st.z_l, self.z_l), (st.z_u, self.z_u)):
            neg = dv < 0
            if neg.any():
                t = min(t, float(np.min(-v[neg] / dv[neg])))
        return t


@dataclass
class _Residuals:
    r_d: np.ndarray  # dual
    r_p: np.ndarray  # equalities
    r_sl: np.ndarray  # lower slacks
    r_su: np.ndarray  # upper slacks
    mu: float  # mean complementarity
    err: float  # KKT error
