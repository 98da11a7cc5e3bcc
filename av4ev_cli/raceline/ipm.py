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

from av4ev_cli.raceline.banded import BandPattern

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
                rr.append(ind[ia]); cc.append(ind[ic]); vv.append(dat[ia] * dat[ic]); who.append(rows_i)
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
        J, E, F = self.J, self.E, self.F
        n, me = self.n, self.me
        scale = 1.0 / max(float(np.linalg.norm(J @ x0 - k)), MIN_RESIDUAL)  # objective ~1/2 at x0
        Js_k = k * scale
        g = -(J.T @ Js_k) * scale  # gradient of the scaled objective at 0
        Hs = self.H * scale**2
        ab0, corner0 = self._base(scale**2)
        width = np.maximum(hi - lo, 0.0)
        x = x0.astype(float).copy()
        nu = np.zeros(me)
        w = F @ x
        push = np.minimum(np.clip(0.05 * width, 1e-4, 0.5), 0.25 * width)  # start strictly inside the box
        s_l = np.maximum(w - lo, push)
        s_u = np.maximum(hi - w, push)
        z_l = np.full(self.m, 1e-2)
        z_u = np.full(self.m, 1e-2)
        p_norm = 1.0 + float(np.abs(np.concatenate([lo, hi])).max())
        ordered = np.empty(n + me)
        order = self.order
        best: tuple[float, tuple] | None = None
        since_best = 0
        steps = 0

        def kkt_solve(fac, r1: np.ndarray, r2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            ordered[order] = np.concatenate([r1, r2])  # unknown i goes to banded position order[i]
            sol = fac.solve(ordered)[order]
            return sol[:n], sol[n:]

        for steps in range(max_iter + 1):
            w = F @ x
            hx, enu, fz = Hs @ x, E.T @ nu, F.T @ (z_l - z_u)
            r_d = hx + g + enu - fz
            r_p = E @ x
            r_sl = w - lo - s_l
            r_su = hi - w - s_u
            mu = float((s_l @ z_l + s_u @ z_u) / (2 * self.m))
            d_norm = 1.0 + max(float(np.abs(g).max()), float(np.abs(hx).max()), float(np.abs(enu).max()),
                               float(np.abs(fz).max()))
            err = max(float(np.abs(r_d).max()) / d_norm,
                      max(float(np.abs(r_p).max()), float(np.abs(r_sl).max()), float(np.abs(r_su).max())) / p_norm,
                      mu / MU_TOL * TOL)
            if not np.isfinite(err):
                break
            if best is None or err < best[0]:
                best, since_best = (err, (x.copy(), nu.copy(), z_l.copy(), z_u.copy())), 0
            else:
                since_best += 1
            if err <= TOL or since_best >= STALL_ITER or steps == max_iter:
                break
            sig_l, sig_u = z_l / s_l, z_u / s_u
            try:
                fac = self.pattern.factor(*self._with_sigma(ab0, corner0, sig_l + sig_u))
            except np.linalg.LinAlgError:
                break

            def direction(r_cl: np.ndarray, r_cu: np.ndarray):
                rhs = -r_d - F.T @ (r_cl / s_l + sig_l * r_sl - r_cu / s_u - sig_u * r_su)
                dx, dnu = kkt_solve(fac, rhs, -r_p)
                fdx = F @ dx
                ds_l = fdx + r_sl
                ds_u = -fdx + r_su
                dz_l = -(r_cl + z_l * ds_l) / s_l
                dz_u = -(r_cu + z_u * ds_u) / s_u
                return dx, dnu, ds_l, ds_u, dz_l, dz_u

            def max_step(d: tuple) -> float:
                """Longest step keeping slacks and multipliers >= 0 (may exceed 1)."""
                t = np.inf
                for v, dv in ((s_l, d[2]), (s_u, d[3]), (z_l, d[4]), (z_u, d[5])):
                    neg = dv < 0
                    if neg.any():
                        t = min(t, float(np.min(-v[neg] / dv[neg])))
                return t

            aff = direction(s_l * z_l, s_u * z_u)
            t_aff = min(1.0, max_step(aff))
            mu_aff = float(((s_l + t_aff * aff[2]) @ (z_l + t_aff * aff[4])
                            + (s_u + t_aff * aff[3]) @ (z_u + t_aff * aff[5])) / (2 * self.m))
            centring = (mu_aff / mu) ** 3 if mu > 0 else 0.0
            d = direction(s_l * z_l + aff[2] * aff[4] - centring * mu, s_u * z_u + aff[3] * aff[5] - centring * mu)
            t = min(1.0, STEP_FRACTION * max_step(d))
            x += t * d[0]
            nu += t * d[1]
            s_l += t * d[2]
            s_u += t * d[3]
            z_l += t * d[4]
            z_u += t * d[5]
        if best is None:
            return IPMResult(x, nu, z_l, z_u, steps, False)
        err, (x, nu, z_l, z_u) = best
        s2 = scale**2  # multipliers of the unscaled problem
        return IPMResult(x, nu / s2, z_l / s2, z_u / s2, steps, bool(err <= ACCEPT * TOL))
