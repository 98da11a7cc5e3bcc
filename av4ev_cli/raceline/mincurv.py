"""Minimum-curvature race line (Heilmeier et al. 2019) as a sparse QP solved with OSQP.

Race line nodes ``r_i = p_i + alpha_i n_i`` (centre line node plus offset along
its left normal); a cubic spline with the centre line's parameter step ``h``
runs through them. QP variables ``z = [alpha, m_x, m_y]`` with the spline's
second derivatives ``M = m / h^2`` (scaled to metres so every block is O(1)),
tied to ``alpha`` by the banded spline equations ``T M = D (p + n alpha)``.

Objective: squared curvature residuals ``e_i`` linearised at a reference
``z0``, ``sum (e0 + G (z - z0))^2``, so ``P = G^T G`` is banded too.

* ``mincurv`` (Heilmeier): one linearisation at the centre line with the first
  derivatives frozen there, ``e_i = sqrt(h) kappa_i``. On a circle this leans
  to the inner edge.
* ``mincurv-iter``: Gauss-Newton on the true discrete objective
  ``sum kappa_i^2 |r'_i| h`` (= integral of kappa^2 ds of the spline, node rule),
  re-linearising first and second derivatives around the last solution, with
  a backtracking line search on the true objective and OSQP warm starts, until
  the objective stops improving.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from av4ev_cli.errors import WorkFailed
from av4ev_cli.raceline.preprocess import Reference
from av4ev_cli.raceline.spline import SplineMaps, curvature, spline_derivatives, spline_maps

METHODS = ("mincurv", "mincurv-iter")
OSQP_SETTINGS = {
    "eps_abs": 1e-3,  # ADMM only has to find the active set; the active-set step below makes it exact
    "eps_rel": 1e-3,
    "max_iter": 20000,
    "polishing": False,  # OSQP's one-shot polish fails on this ill-conditioned (4th-difference) Hessian
    "verbose": False,
    "adaptive_rho": True,
}
MAX_ACTIVE_SET_STEPS = 3  # primal-dual active-set refinement steps after OSQP
REG = 1e-10  # relative Tikhonov term on alpha in the active-set KKT (keeps it non-singular)
MAX_ITER = 25  # Gauss-Newton iterations of mincurv-iter
REL_TOL = 5e-4  # stop when the true objective improves by less than this (relative)


@dataclass
class QPStats:
    """What the solver did: iterations, OSQP iterations, per-stage seconds, objective history."""

    iterations: int = 0
    osqp_iterations: int = 0
    setup_s: float = 0.0
    solve_s: float = 0.0
    active_set_s: float = 0.0
    active_set_steps: int = 0
    exact: bool = True  # every QP ended with a converged active-set step
    objective: list[float] = field(default_factory=list)


def race_nodes(ref: Reference, alpha_m: np.ndarray) -> np.ndarray:
    """Race line nodes ``p + alpha n`` (N, 2)."""
    return ref.xy_m + ref.normals * alpha_m[:, None]


def true_objective(ref: Reference, alpha_m: np.ndarray) -> float:
    """``sum kappa_i^2 |r'_i| h`` of the spline through the race nodes (approximates int kappa^2 ds)."""
    d1, d2 = spline_derivatives(race_nodes(ref, alpha_m), ref.step_m, ref.closed)
    return float(np.sum(curvature(d1, d2) ** 2 * np.hypot(d1[:, 0], d1[:, 1])) * ref.step_m)


def _residual_jacobian(ref: Reference, maps: SplineMaps, alpha0: np.ndarray, full: bool
                       ) -> tuple[np.ndarray, sp.csc_matrix, np.ndarray]:
    """Residuals e(z0), their sparse Jacobian G (N x 3N) and z0, linearised at ``alpha0``.

    ``full``: e = sqrt(h) kappa sqrt(|r'|), both derivatives free (mincurv-iter).
    Otherwise e = sqrt(h) kappa with the first derivatives frozen at the reference.
    """
    h = ref.step_m
    r0 = race_nodes(ref, alpha0)
    d1, d2 = spline_derivatives(r0, h, ref.closed)
    a, b = d1[:, 0], d1[:, 1]
    c, d = d2[:, 0], d2[:, 1]
    q = a * a + b * b
    w = a * d - b * c
    sh = np.sqrt(h)
    if full:
        p = 1.25
        qp = q**-p
        ea = sh * (d * qp - 2 * p * a * w * qp / q)
        eb = sh * (-c * qp - 2 * p * b * w * qp / q)
        ec, ed = -sh * b * qp, sh * a * qp
        e0 = sh * w * qp
    else:
        ea = eb = np.zeros_like(a)
        qp = q**-1.5
        ec, ed = -sh * b * qp, sh * a * qp
        e0 = sh * w * qp
    nx, ny = ref.normals[:, 0], ref.normals[:, 1]
    Da, Db = sp.diags(ea), sp.diags(eb)
    g_alpha = Da @ maps.F1x @ sp.diags(nx) + Db @ maps.F1x @ sp.diags(ny)
    g_mx = (Da @ maps.F1m + sp.diags(ec)) / (h * h)
    g_my = (Db @ maps.F1m + sp.diags(ed)) / (h * h)
    G = sp.hstack([g_alpha, g_mx, g_my], format="csc")
    z0 = np.concatenate([alpha0, c * h * h, d * h * h])
    return e0, G, z0


def _constraints(ref: Reference, maps: SplineMaps, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[sp.csc_matrix, np.ndarray, np.ndarray]:
    """Banded spline equalities ``(T/h^2) m - D diag(n) alpha = D p`` and the alpha box."""
    n = maps.n
    h2 = ref.step_m**2
    Tm = maps.T / h2
    nx, ny = ref.normals[:, 0], ref.normals[:, 1]
    Z = sp.csc_matrix((n, n))
    A = sp.vstack([
        sp.hstack([-maps.D @ sp.diags(nx), Tm, Z]),
        sp.hstack([-maps.D @ sp.diags(ny), Z, Tm]),
        sp.hstack([sp.identity(n), Z, Z]),
    ], format="csc")
    rhs = np.concatenate([maps.D @ ref.xy_m[:, 0], maps.D @ ref.xy_m[:, 1]])
    return A, np.concatenate([rhs, lo]), np.concatenate([rhs, hi])


def _solve_qp(e0: np.ndarray, G: sp.csc_matrix, z0: np.ndarray, A: sp.csc_matrix, l: np.ndarray,
              u: np.ndarray, t_lu, warm: tuple[np.ndarray, np.ndarray] | None, stats: QPStats
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimise ||e0 + G (z - z0)||^2 subject to l <= A z <= u (A: 2N spline rows, then the alpha box).

    Returns (z, x, y): the refined solution z = [alpha, m_x, m_y] and OSQP's
    primal/dual iterates for warm starts. WorkFailed if OSQP fails.

    Least-squares form (OSQP's advice): the residuals are extra variables ``e``
    (scaled to O(1)) with ``P = I`` on them and ``G z - e/sigma = G z0 - e0`` as
    banded equality rows, so P stays diagonal and the KKT matrix sparse.
    """
    t0 = time.perf_counter()
    n_r, n_z = G.shape
    sigma = 1.0 / max(float(np.sqrt(e0 @ e0 / n_r)), 1e-12)  # e_scaled = sigma e ~ O(1)
    P = sp.diags(np.concatenate([np.zeros(n_z), np.ones(n_r)]), format="csc")
    qv = np.zeros(n_z + n_r)
    k = G @ z0 - e0
    AA = sp.vstack([
        sp.hstack([A, sp.csc_matrix((A.shape[0], n_r))]),
        sp.hstack([G, sp.diags(np.full(n_r, -1.0 / sigma))]),
    ], format="csc")
    ll = np.concatenate([l, k])
    uu = np.concatenate([u, k])
    prob = osqp.OSQP()
    prob.setup(P, qv, AA, ll, uu, **OSQP_SETTINGS)
    if warm is not None:
        prob.warm_start(x=warm[0], y=warm[1])
    t1 = time.perf_counter()
    res = prob.solve(raise_error=False)
    t2 = time.perf_counter()
    stats.setup_s += t1 - t0
    stats.solve_s += t2 - t1
    stats.osqp_iterations += int(res.info.iter)
    status = str(res.info.status).lower()
    if status not in ("solved", "solved inaccurate") or res.x is None or not np.all(np.isfinite(res.x)):
        raise WorkFailed(f"race line QP not solved: OSQP status '{res.info.status}' after {res.info.iter} "
                         "iterations (try a larger --step or a smaller --margin)")
    x = np.asarray(res.x)
    n = A.shape[0] - 2 * (A.shape[0] // 3)
    m_eq = A.shape[0] - n
    z = _active_set_refine(G, k, A[:m_eq], l[:m_eq], l[m_eq:], u[m_eq:], x[:n_z],
                           np.asarray(res.y)[m_eq:m_eq + n], t_lu, stats)
    return z, x, np.asarray(res.y)


def _active_set_refine(G: sp.csc_matrix, k: np.ndarray, C: sp.csc_matrix, b: np.ndarray, lo: np.ndarray,
                       hi: np.ndarray, x0: np.ndarray, y0: np.ndarray, t_lu, stats: QPStats) -> np.ndarray:
    """Refine OSQP's approximate minimiser of ||G z - k||^2, C z = b, lo <= z[:n] <= hi.

    Primal-dual active sets (Hintermueller, Ito, Kunisch 2002): the bounds OSQP's
    multipliers mark active are fixed and the rest is one sparse KKT solve;
    bounds are added where that solution leaves the box and released where the
    multiplier has the wrong sign, until the sets stop changing (then the result
    is the exact QP optimum). Each iterate is made feasible (alpha clipped, the
    spline's second derivatives recomputed) and the best one by QP objective
    is returned, so the result is never worse than OSQP's.
    """
    t0 = time.perf_counter()
    n = len(lo)
    nz = G.shape[1]

    def feasible(z: np.ndarray) -> tuple[np.ndarray, float]:
        a = np.clip(z[:n], lo, hi)
        rhs = b + (C[:, :n] @ a) * -1.0  # T/h^2 m = D p + D n alpha, with C = [-D n, T/h^2]
        m = t_lu(rhs)
        zz = np.concatenate([a, m])
        r = G @ zz - k
        return zz, float(r @ r)

    best, f_best = feasible(x0)
    H = (G.T @ G).tocsc()
    reg = REG * float(abs(H.diagonal()).max() or 1.0)
    H = H + sp.diags(np.concatenate([np.full(n, reg), np.zeros(nz - n)]))
    g = -(G.T @ k)
    ytol = 1e-6 * float(np.max(np.abs(y0)) or 1.0)  # OSQP: y < 0 at an active lower bound, > 0 upper
    at_lo = y0 < -ytol
    at_hi = (y0 > ytol) & ~at_lo
    stats.exact = False
    for _ in range(MAX_ACTIVE_SET_STEPS):
        stats.active_set_steps += 1
        fixed = at_lo | at_hi
        free = np.concatenate([np.flatnonzero(~fixed), np.arange(n, nz)])
        z = np.zeros(nz)
        z[:n][at_lo], z[:n][at_hi] = lo[at_lo], hi[at_hi]
        Cf = C[:, free]
        rhs = np.concatenate([-(g + H @ z)[free], b - C @ z])
        K = sp.bmat([[H[free][:, free], Cf.T], [Cf, None]], format="csc")
        try:
            sol = splu(K, permc_spec="COLAMD", diag_pivot_thresh=0.01).solve(rhs)
        except RuntimeError:  # singular KKT
            break
        if not np.all(np.isfinite(sol)):
            break
        z[free] = sol[: len(free)]
        nu = sol[len(free):]
        r = (H @ z + g + C.T @ nu)[:n]  # gradient of the Lagrangian in alpha (0 where free)
        a = z[:n]
        new_lo = np.where(fixed, at_lo & (r >= 0), a < lo - 1e-12)
        new_hi = np.where(fixed, at_hi & (r <= 0), a > hi + 1e-12)
        cand, f = feasible(z)
        if f < f_best:
            best, f_best = cand, f
        if np.array_equal(new_lo, at_lo) and np.array_equal(new_hi, at_hi):
            stats.exact = True
            break
        at_lo, at_hi = new_lo, new_hi & ~new_lo
    stats.active_set_s += time.perf_counter() - t0
    return best


def solve_alpha(ref: Reference, lo: np.ndarray, hi: np.ndarray, method: str = "mincurv-iter",
                max_iter: int = MAX_ITER) -> tuple[np.ndarray, QPStats]:
    """Offsets ``alpha`` (metres along the left normals) of the minimum-curvature line."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}")
    maps = spline_maps(len(ref.xy_m), ref.step_m, ref.closed)
    A, l, u = _constraints(ref, maps, lo, hi)
    lu_t = splu((maps.T / ref.step_m**2).tocsc())

    def t_lu(rhs: np.ndarray) -> np.ndarray:  # [m_x; m_y] from the spline rows' right-hand side
        return lu_t.solve(rhs.reshape(2, -1).T).T.ravel()

    stats = QPStats()
    alpha = np.clip(np.zeros(len(lo)), lo, hi)
    e0, G, z0 = _residual_jacobian(ref, maps, alpha, full=False)
    z, x, y = _solve_qp(e0, G, z0, A, l, u, t_lu, None, stats)
    alpha = np.clip(z[: len(lo)], lo, hi)
    stats.iterations = 1
    f = true_objective(ref, alpha)
    stats.objective.append(f)
    if method == "mincurv":
        return alpha, stats
    alpha_c = np.clip(np.zeros(len(lo)), lo, hi)  # the linearised optimum can be worse than the centre
    f_c = true_objective(ref, alpha_c)
    if f_c < f:
        alpha, f = alpha_c, f_c
        x = y = None
    for _ in range(max_iter - 1):
        e0, G, z0 = _residual_jacobian(ref, maps, alpha, full=True)
        z, x, y = _solve_qp(e0, G, z0, A, l, u, t_lu, None if x is None else (x, y), stats)
        stats.iterations += 1
        step = np.clip(z[: len(lo)], lo, hi) - alpha
        t, f_new = 1.0, np.inf
        while t > 1e-3:  # backtracking on the true objective (the box is convex)
            f_new = true_objective(ref, alpha + t * step)
            if f_new < f:
                break
            t *= 0.5
        if not f_new < f:
            break
        alpha = alpha + t * step
        improvement = (f - f_new) / f
        f = f_new
        stats.objective.append(f)
        if improvement < REL_TOL:
            break
    return alpha, stats
