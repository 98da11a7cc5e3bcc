"""Minimum-curvature race line (Heilmeier et al. 2019) as a sparse, banded QP.

Race line nodes ``r_i = p_i + alpha_i n_i`` (centre line node plus offset along
its left normal); a cubic spline with the centre line's parameter step ``h``
runs through them. The QP's variables are that spline's B-spline control
points ``c`` (two per node, :class:`~av4ev_cli.raceline.spline.BSplineMaps`),
as offsets ``d = c - c_ref`` from the centre line's own (so every row is in
metres of offset, not of map coordinates). Node positions and both
derivatives are then banded linear maps of ``d``, and the nodes are tied to
their normals by banded equalities::

    t_i . (S d)_i = 0              (node i stays on its normal line)
    lo_i <= n_i . (S d)_i <= hi_i  (alpha_i, within the track)

Objective: squared curvature residuals ``e_i`` linearised at a reference
``d0``, ``|e0 + J (d - d0)|^2``, ``J`` banded (three nodes a row).

* ``mincurv`` (Heilmeier): one linearisation at the centre line with the first
  derivatives frozen there, ``e_i = sqrt(h) kappa_i``. On a circle this leans
  to the inner edge.
* ``mincurv-iter``: Gauss-Newton on the true discrete objective
  ``sum kappa_i^2 |r'_i| h`` (= integral of kappa^2 ds of the spline, node rule),
  re-linearising first and second derivatives around the last solution, with
  a backtracking line search on the true objective, until it stops improving.

Solver: each QP is solved by a primal-dual interior-point method whose KKT
systems are banded (:mod:`.ipm`, :mod:`.banded`), so its cost is linear in N.
OSQP then takes the same sparse QP warm-started at that solution and confirms
it (it stops at once at its own tolerance, with the same offsets); if the
interior-point method fails, OSQP solves the QP alone from its best iterate.
The offset bounds of a QP may be widened by ``MIN_WIDTH_M`` (0.1 mm) where
they are narrower than that.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.raceline.ipm import MIN_RESIDUAL, BoxLSQ
from av4ev_cli.raceline.preprocess import Reference
from av4ev_cli.raceline.spline import BSplineMaps, bspline_maps, curvature, spline_derivatives

METHODS = ("mincurv", "mincurv-iter")
OSQP_SETTINGS = {  # on the QP scaled to objective 1/2 at its start, so the tolerances are relative
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 100000,  # in all, when OSQP solves a QP alone (the interior-point method failed)
    "check_termination": 5,
    "adaptive_rho_interval": 25,  # fixed (not timed): runs are repeatable, and slices of whole intervals ...
    "polishing": False,
    "verbose": False,
}
OSQP_SLICE_S = 0.2  # OSQP's C code runs about this long per call: Ctrl-C and SIGTERM are handled in between
OSQP_FIRST_SLICE_ITER = 50  # iterations of the first call (and the fewest of any), before its speed is known
# ... continue exactly as one call would: slices are whole multiples of the rho interval
CONFIRM_ITER = 25  # OSQP confirms the interior-point solution if it stops within this many iterations ...
CONFIRM_TOL_M = 1e-3  # ... with every offset alpha within this of the interior-point one
CONFIRM_MAX_ITER = 200  # a confirmation that has not ended by then does not confirm (it is reported, not ground at)
ACTIVE_TOL_M = 1e-6  # a bound this close counts as active when the multipliers are handed to OSQP
MAX_ITER = 25  # Gauss-Newton iterations of mincurv-iter
REL_TOL = 5e-4  # stop when the true objective improves by less than this (relative)
MIN_WIDTH_M = 1e-4  # offset ranges narrower than this are widened to it (the interior-point method needs room)
_OSQP_SOLVED_INACCURATE, _OSQP_MAX_ITER, _OSQP_SIGINT = 2, 7, 10  # OSQP's status values (osqp.SolverStatus)


@dataclass
class QPStats:
    """What the solver did: QPs, interior-point and OSQP iterations (all reported in the summary)."""

    iterations: int = 0  # QPs solved (Gauss-Newton steps)
    ipm_iterations: int = 0
    osqp_iterations: int = 0
    osqp_checked: int = 0  # QPs whose interior-point solution OSQP confirmed
    osqp_unconfirmed: int = 0  # QPs OSQP did not confirm within CONFIRM_MAX_ITER (the interior-point one was kept)
    ipm_failed: int = 0  # QPs the interior-point method did not solve (OSQP solved them alone)


def race_nodes(ref: Reference, alpha_m: np.ndarray) -> np.ndarray:
    """Race line nodes ``p + alpha n`` (N, 2)."""
    return ref.xy_m + ref.normals * alpha_m[:, None]


def true_objective(ref: Reference, alpha_m: np.ndarray) -> float:
    """``sum kappa_i^2 |r'_i| h`` of the spline through the race nodes (approximates int kappa^2 ds)."""
    d1, d2 = spline_derivatives(race_nodes(ref, alpha_m), ref.step_m, ref.closed)
    return float(np.sum(curvature(d1, d2) ** 2 * np.hypot(d1[:, 0], d1[:, 1])) * ref.step_m)


def _coordinate_rows(m: sp.csr_matrix) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """(N x 2N) maps of interleaved control points ``[cx_0, cy_0, cx_1, ...]`` to m @ cx and m @ cy."""
    return sp.kron(m, np.array([[1.0, 0.0]]), format="csr"), sp.kron(m, np.array([[0.0, 1.0]]), format="csr")


@dataclass(frozen=True)
class _Problem:
    """The parts of the QP that do not change between Gauss-Newton steps."""

    ref: Reference
    maps: BSplineMaps
    d1x: sp.csr_matrix
    d1y: sp.csr_matrix
    d2x: sp.csr_matrix
    d2y: sp.csr_matrix
    E: sp.csr_matrix  # tangential offsets of the nodes (must be 0)
    F: sp.csr_matrix  # normal offsets of the nodes (alpha)
    c_ref: np.ndarray  # interleaved control points of the centre line
    zeros: np.ndarray  # (N,)
    order: np.ndarray  # KKT unknowns [c; nu] -> node-by-node banded positions

    @classmethod
    def build(cls, ref: Reference) -> _Problem:
        n = len(ref.xy_m)
        maps = bspline_maps(n, ref.step_m, ref.closed)
        sx, sy = _coordinate_rows(maps.S)
        d1x, d1y = _coordinate_rows(maps.D1)
        d2x, d2y = _coordinate_rows(maps.D2)
        nx, ny = ref.normals[:, 0], ref.normals[:, 1]
        tx, ty = ny, -nx  # unit tangent: the left normal turned clockwise
        E = (sp.diags(tx) @ sx + sp.diags(ty) @ sy).tocsr()
        F = (sp.diags(nx) @ sx + sp.diags(ny) @ sy).tocsr()
        node = np.arange(n)
        order = np.concatenate([np.column_stack([3 * node, 3 * node + 1]).ravel(), 3 * node + 2])
        c_ref = maps.control_points(ref.xy_m).ravel()
        return cls(ref, maps, d1x, d1y, d2x, d2y, E, F, c_ref, np.zeros(n), order)

    def offsets(self, alpha_m: np.ndarray) -> np.ndarray:
        """Control-point offsets d (2N,) of the spline through ``p + alpha n``."""
        return self.maps.control_points(race_nodes(self.ref, alpha_m)).ravel() - self.c_ref

    def alpha(self, d: np.ndarray) -> np.ndarray:
        return self.F @ d

    def linearise(self, d0: np.ndarray, full: bool) -> tuple[sp.csr_matrix, np.ndarray]:
        """Jacobian J (N x 2N) and target k with residuals ``e(d) ~ J d - k`` about ``d0``.

        ``full``: e = sqrt(h) kappa sqrt(|r'|), both derivatives free (mincurv-iter).
        Otherwise e = sqrt(h) kappa with the first derivatives frozen at ``d0``.
        """
        c0 = self.c_ref + d0
        a, b = self.d1x @ c0, self.d1y @ c0
        c, d = self.d2x @ c0, self.d2y @ c0
        q = a * a + b * b
        w = a * d - b * c
        sh = np.sqrt(self.ref.step_m)
        p = 1.25 if full else 1.5
        qp = q**-p
        e0 = sh * w * qp
        ec, ed = -sh * b * qp, sh * a * qp
        J = sp.diags(ec) @ self.d2x + sp.diags(ed) @ self.d2y
        if full:
            ea = sh * (d * qp - 2 * p * a * w * qp / q)
            eb = sh * (-c * qp - 2 * p * b * w * qp / q)
            J = J + sp.diags(ea) @ self.d1x + sp.diags(eb) @ self.d1y
        J = J.tocsr()
        return J, J @ d0 - e0


def _osqp(J: sp.csr_matrix, k: np.ndarray, prob: _Problem, lo: np.ndarray, hi: np.ndarray,
          warm: tuple[np.ndarray, np.ndarray] | None, stats: QPStats, max_iter: int | None = None) -> Any:
    """OSQP on the same QP, ``1/2 d^T P d + q^T d`` with ``P = s^2 J^T J``, ``q = -s^2 J^T k``, [E; F] rows.

    ``s`` scales the objective to 1/2 at the start (``warm``'s primal, else 0),
    as the interior-point method does, so OSQP's tolerances are relative;
    ``warm``'s multipliers are those of the unscaled QP. At most ``max_iter``
    iterations (default ``OSQP_SETTINGS``), run in slices of ``OSQP_SLICE_S``
    (:func:`_run_sliced`). None if OSQP refuses the problem (non-finite data).
    """
    import osqp  # only when a QP is solved: `av4ev --help` and the other commands do not load it

    budget = int(OSQP_SETTINGS["max_iter"]) if max_iter is None else max_iter
    d0 = np.zeros(J.shape[1]) if warm is None else warm[0]
    s2 = 1.0 / max(float(np.linalg.norm(J @ d0 - k)), MIN_RESIDUAL) ** 2
    A = sp.vstack([prob.E, prob.F], format="csc")
    solver = osqp.OSQP()
    settings = {**OSQP_SETTINGS, "max_iter": budget}
    try:
        solver.setup(sp.triu(J.T @ J, format="csc") * s2, -(J.T @ k) * s2, A,
                     np.concatenate([prob.zeros, lo]), np.concatenate([prob.zeros, hi]), **settings)
    except ValueError:
        return None
    if warm is not None:
        solver.warm_start(x=warm[0], y=warm[1] * s2)
    return _run_sliced(solver, budget, stats)


def _run_sliced(solver: Any, budget: int, stats: QPStats) -> Any:
    """Run OSQP until it ends or ``budget`` iterations, in slices of about ``OSQP_SLICE_S``, continuing warm.

    Each call to OSQP's C code gets an iteration cap sized from the last slice's
    speed, so the code returns often. Ctrl-C and SIGTERM are held while a slice
    runs and handled by Python when it returns (see ``_signals_held``); should
    another thread take a Ctrl-C, OSQP's own handler reports it (status
    'interrupted', raised here as KeyboardInterrupt). OSQP continues from its own iterate, so the
    answer is the one a single call would give. ``res.info.iter`` is the total.
    (OSQP's ``time_limit`` is not used: a run stopped by it continues differently.)
    """
    done, chunk = 0, OSQP_FIRST_SLICE_ITER
    while True:
        n = min(chunk, budget - done)
        solver.update_settings(max_iter=n)
        t0 = time.perf_counter()
        with _c_stdout_silenced(), _signals_held():
            res = solver.solve(raise_error=False)
        took = time.perf_counter() - t0
        it = int(res.info.iter)
        done += it
        stats.osqp_iterations += it
        status = int(res.info.status_val)
        if status == _OSQP_SIGINT:
            raise KeyboardInterrupt
        # at its iteration cap OSQP says 'solved inaccurate' if the loose tolerances hold: a slice's cap is not the end
        sliced_off = status in (_OSQP_MAX_ITER, _OSQP_SOLVED_INACCURATE) and it >= n
        if not sliced_off or done >= budget:
            res.info.iter = done
            return res
        step = int(OSQP_SETTINGS["adaptive_rho_interval"])
        chunk = max(int(OSQP_SLICE_S * it / max(took, 1e-6)) // step * step, OSQP_FIRST_SLICE_ITER)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM stay pending in this thread while the block runs, and are delivered after it.

    OSQP installs its own SIGINT handler for each solve and clears its flag at
    the start of the next: a Ctrl-C that lands after a slice's last check was
    lost (the solve went on for minutes). Held, it reaches Python's handler as
    soon as the slice returns (about ``OSQP_SLICE_S``)."""
    held = {signal.SIGINT, signal.SIGTERM}
    try:
        before = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    except (AttributeError, OSError, ValueError):  # no POSIX thread signals here: OSQP's own handler only
        yield
        return
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


@contextlib.contextmanager
def _c_stdout_silenced() -> Iterator[None]:
    """File descriptor 1 goes to /dev/null while the block runs (what C code prints there is dropped)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError, AttributeError):  # no real stdout: nothing to protect
        yield
        return
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
        finally:
            os.close(devnull)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _qp_objective(prob: _Problem, J: sp.csr_matrix, k: np.ndarray, alpha_m: np.ndarray) -> float:
    r = J @ prob.offsets(alpha_m) - k
    return float(r @ r)


def _solve_qp(prob: _Problem, J: sp.csr_matrix, k: np.ndarray, lo: np.ndarray, hi: np.ndarray, d0: np.ndarray,
              stats: QPStats) -> np.ndarray:
    """Offsets alpha minimising |J d - k|^2 over the node-on-normal, in-track control points (start ``d0``).

    The interior-point solution goes to OSQP as a warm start, with the
    multipliers of inactive bounds set to zero (at the optimum that is OSQP's
    fixed point). It is confirmed when OSQP stops at once (``CONFIRM_ITER``)
    with the same offsets (``CONFIRM_TOL_M``); a confirmation gets at most
    ``CONFIRM_MAX_ITER`` iterations, and of the two answers the one with the
    lower QP objective is kept. If the interior-point method fails, OSQP solves
    the QP alone, started from its best iterate.
    """
    hi = np.maximum(hi, lo + MIN_WIDTH_M)
    ipm = BoxLSQ(J, prob.E, prob.F, prob.order).solve(k, lo, hi, d0)
    stats.ipm_iterations += ipm.iterations
    if not ipm.converged:
        stats.ipm_failed += 1
        return _osqp_alone(prob, J, k, lo, hi, ipm, stats)
    alpha_ipm = np.clip(prob.alpha(ipm.x), lo, hi)
    a = prob.alpha(ipm.x)
    active = (a - lo < ACTIVE_TOL_M) | (hi - a < ACTIVE_TOL_M)
    warm = (ipm.x, np.concatenate([ipm.nu, np.where(active, ipm.z_hi - ipm.z_lo, 0.0)]))
    res = _osqp(J, k, prob, lo, hi, warm, stats, max_iter=CONFIRM_MAX_ITER)
    alpha_osqp = _osqp_alpha(prob, res, lo, hi)
    if alpha_osqp is not None and str(res.info.status).lower() == "solved" and res.info.iter <= CONFIRM_ITER \
            and float(np.abs(alpha_osqp - alpha_ipm).max()) <= CONFIRM_TOL_M:
        stats.osqp_checked += 1
        return alpha_ipm
    stats.osqp_unconfirmed += 1
    if alpha_osqp is None:
        return alpha_ipm
    return min((alpha_ipm, alpha_osqp), key=lambda al: _qp_objective(prob, J, k, al))


def _osqp_alpha(prob: _Problem, res: Any, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """OSQP's offsets if it solved the QP (accurately or not), else None."""
    status = "" if res is None else str(res.info.status).lower()
    if status not in ("solved", "solved inaccurate") or res.x is None or not bool(np.all(np.isfinite(res.x))):
        return None
    return np.clip(prob.alpha(np.asarray(res.x)), lo, hi)


def _osqp_alone(prob: _Problem, J: sp.csr_matrix, k: np.ndarray, lo: np.ndarray, hi: np.ndarray, ipm: Any,
                stats: QPStats) -> np.ndarray:
    """OSQP solves the QP the interior-point method could not, started from its best iterate."""
    finite = bool(np.all(np.isfinite(ipm.x)))
    warm = (ipm.x, np.zeros(prob.E.shape[0] + prob.F.shape[0])) if finite else None
    res = _osqp(J, k, prob, lo, hi, warm, stats)
    alpha = _osqp_alpha(prob, res, lo, hi)
    if alpha is None:
        why = "refused the problem (non-finite data)" if res is None else \
            f"ended '{res.info.status}' after {res.info.iter} iterations"
        raise WorkFailed(f"race line QP not solved: the interior-point method did not converge and OSQP {why} "
                         "(try a coarser step or a smaller margin)")
    return alpha


def solve_alpha(ref: Reference, lo: np.ndarray, hi: np.ndarray, method: str = "mincurv-iter",
                max_iter: int = MAX_ITER, progress: Callable[[int, int], None] | None = None
                ) -> tuple[np.ndarray, QPStats]:
    """Offsets ``alpha`` (metres along the left normals) of the minimum-curvature line.

    ``progress(qps_done, qps_at_most)`` is called after each QP (a progress bar for long solves).
    """
    at_most = 1 if method == "mincurv" else max_iter

    def done_one() -> None:
        if progress is not None:
            progress(stats.iterations, at_most)

    if method not in METHODS:
        raise InputError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}", "method")
    prob = _Problem.build(ref)
    stats = QPStats()
    alpha_c = np.clip(np.zeros(len(lo)), lo, hi)
    d0 = prob.offsets(alpha_c)
    J, k = prob.linearise(d0, full=False)
    alpha = _solve_qp(prob, J, k, lo, hi, d0, stats)
    stats.iterations = 1
    done_one()
    f = true_objective(ref, alpha)
    if method == "mincurv":
        return alpha, stats
    f_c = true_objective(ref, alpha_c)
    if f_c < f:  # the linearised optimum can be worse than the centre line
        alpha, f = alpha_c, f_c
    for _ in range(max_iter - 1):
        d0 = prob.offsets(alpha)
        J, k = prob.linearise(d0, full=True)
        step = _solve_qp(prob, J, k, lo, hi, d0, stats) - alpha
        stats.iterations += 1
        done_one()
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
        if improvement < REL_TOL:
            break
    return alpha, stats
