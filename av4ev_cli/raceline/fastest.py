"""Shortest and fastest race lines: the length term, the curvature/length compromise and the lap-time search.

Same variables and constraints as :mod:`.mincurv` (the B-spline control-point
offsets ``d``, nodes on their normals, offsets within the margins). Only the
objective changes:

* **length term**: the race nodes ``r_i = p_i + alpha_i n_i`` are linear in
  ``d``, so each segment ``r_(i+1) - r_i`` is too. ``sum |r_(i+1) - r_i|^2 / l_i``
  with ``l_i`` the segment lengths of a reference line equals the length at that
  reference and is its quadratic (iteratively reweighted) model elsewhere.
  ``shortest`` minimises it, re-weighting at the last solution until the true
  length stops improving.
* **compromise** (Braghin et al. 2008): ``w * K/K0 + (1 - w) * L/L0`` with ``K``
  the one-shot linearised curvature term of ``mincurv`` and ``L`` the length
  term, each divided by its value at the centre line so that ``w`` is a pure
  number. One QP per weight: ``w = 1`` is ``mincurv``, ``w = 0`` the first
  shortest QP.
* ``fastest`` minimises the lap time of the velocity profile: the centre line,
  ``mincurv-iter``, ``shortest`` and ``mincurv`` are tried, then (unless both
  ends of the compromise are well behind) a golden-section search on
  ``log10(w / (1 - w))`` over ``BRACKET``; the fastest of every line tried is
  kept, so it is never slower than any of them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from av4ev_cli.raceline.mincurv import QPStats, _coordinate_rows, _Problem, _solve_qp, race_nodes, solve_alpha
from av4ev_cli.raceline.preprocess import Reference

SEARCH_METHODS = ("shortest", "fastest")
SHORTEST_MAX_QPS = 1  # reweighting QPs of `shortest` at most (a second one shortens purdue-gp by 0.005 %)
SHORTEST_REL_TOL = 1e-4  # stop when the length improves by less than this (relative)
BRACKET = (-3.0, 1.0)  # log10(w / (1 - w)) of the golden-section search (w = 0 and 1 are tried before it)
GOLDEN_ITER = 3  # golden-section steps (one more weight each, after the first two)
SKIP_REFINE = 1e-3  # no search when shortest and mincurv are this much (relative) above the best line
Evaluate = Callable[[np.ndarray], tuple[float, float]]  # alpha -> (lap_time_s, length_m)


@dataclass
class Candidate:
    """A line the search tried."""

    method: str  # "centre line", "mincurv", "mincurv-iter", "shortest" or "w=0.001"
    lap_time_s: float
    length_m: float
    weight: float | None = None

    def as_dict(self) -> dict[str, object]:
        out: dict[str, object] = {"method": self.method, "lap_time_s": round(self.lap_time_s, 4),
                                  "length_m": round(self.length_m, 3)}
        if self.weight is not None:
            out["weight"] = float(f"{self.weight:.6g}")
        return out


@dataclass
class SearchResult:
    """What ``fastest``/``shortest`` chose and what they tried."""

    selected: str
    candidates: list[Candidate] = field(default_factory=list)

    def summary(self) -> dict[str, object]:
        return {"selected": self.selected, "candidates": [c.as_dict() for c in self.candidates]}


class Compromise:
    """The QPs of the curvature/length compromise on one reference (the parts that do not change)."""

    def __init__(self, ref: Reference, lo: np.ndarray, hi: np.ndarray) -> None:
        self.ref, self.lo, self.hi = ref, lo, hi
        self.prob = _Problem.build(ref)
        n = len(ref.xy_m)
        sx, sy = _coordinate_rows(self.prob.maps.S)
        if ref.closed:
            nxt = sp.csr_matrix((np.ones(n), (np.arange(n), (np.arange(n) + 1) % n)), shape=(n, n))
            diff = (nxt - sp.identity(n, format="csr")).tocsr()
        else:
            diff = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n), format="csr")
        self.gx, self.gy = (diff @ sx).tocsr(), (diff @ sy).tocsr()  # segment vectors less the centre line's
        self.dp = diff @ ref.xy_m  # centre-line segment vectors
        self.alpha_c = np.clip(np.zeros(n), lo, hi)
        self.d_c = self.prob.offsets(self.alpha_c)
        self.jk, self.kk = self.prob.linearise(self.d_c, full=False)
        self.k0 = max(float(np.sum((self.jk @ self.d_c - self.kk) ** 2)), 1e-12)
        self.l0 = float(np.sum(np.hypot(self.dp[:, 0], self.dp[:, 1])))
        self._centre_rows = self.length_rows(self.alpha_c)  # every weight of the search reweights here

    def length_rows(self, alpha_ref: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """J, k of the length term reweighted at the line of offsets ``alpha_ref`` (its value there: its length)."""
        xy = race_nodes(self.ref, alpha_ref)
        seg = np.diff(xy, axis=0, append=xy[:1])
        if not self.ref.closed:
            seg = seg[:-1]
        wgt = 1.0 / np.sqrt(np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-6))
        W = sp.diags(wgt)
        return sp.vstack([W @ self.gx, W @ self.gy], format="csr"), -np.concatenate([wgt * self.dp[:, 0],
                                                                                    wgt * self.dp[:, 1]])

    def solve(self, w: float, stats: QPStats, alpha_ref: np.ndarray | None = None) -> np.ndarray:
        """Offsets minimising ``w K/K0 + (1 - w) L/L0`` (length reweighted at ``alpha_ref``, default the centre)."""
        jl, kl = self._centre_rows if alpha_ref is None else self.length_rows(alpha_ref)
        a, b = math.sqrt(max(w, 0.0) / self.k0), math.sqrt(max(1.0 - w, 0.0) / self.l0)
        parts = [(a, self.jk, self.kk)] if a > 0 else []
        if b > 0:
            parts.append((b, jl, kl))
        J = sp.vstack([s * m for s, m, _ in parts], format="csr")
        k = np.concatenate([s * v for s, _, v in parts])
        d0 = self.d_c if alpha_ref is None else self.prob.offsets(alpha_ref)
        alpha = _solve_qp(self.prob, J, k, self.lo, self.hi, d0, stats)
        stats.iterations += 1
        return alpha


def _length_m(ref: Reference, alpha_m: np.ndarray) -> float:
    xy = race_nodes(ref, alpha_m)
    seg = np.diff(xy, axis=0, append=xy[:1]) if ref.closed else np.diff(xy, axis=0)
    return float(np.sum(np.hypot(seg[:, 0], seg[:, 1])))


def shortest_alpha(comp: Compromise, stats: QPStats, done: Callable[[], None] | None = None) -> np.ndarray:
    """The shortest line: the length term, re-weighted at the last solution until the length stops improving."""
    alpha = comp.solve(0.0, stats)
    if done is not None:
        done()
    length = _length_m(comp.ref, alpha)
    for _ in range(SHORTEST_MAX_QPS - 1):
        new = comp.solve(0.0, stats, alpha_ref=alpha)
        if done is not None:
            done()
        new_length = _length_m(comp.ref, new)
        if not new_length < length:
            break
        gain = (length - new_length) / length
        alpha, length = new, new_length
        if gain < SHORTEST_REL_TOL:
            break
    return alpha


def laps_of(tried: list[tuple[Candidate, np.ndarray]], names: tuple[str, ...]) -> list[float]:
    """Lap times of the candidates called ``names``."""
    return [c.lap_time_s for c, _ in tried if c.method in names]


def _weight(logit: float) -> float:
    return 1.0 / (1.0 + 10.0 ** (-logit))


def search_alpha(ref: Reference, lo: np.ndarray, hi: np.ndarray, method: str, evaluate: Evaluate,
                 progress: Callable[[int, int], None] | None = None) -> tuple[np.ndarray, QPStats, SearchResult]:
    """Offsets of the ``shortest`` or ``fastest`` line, the solver's counts, and what was tried.

    ``evaluate(alpha)`` gives the lap time and length of a line (the caller's vehicle and speed profile).
    """
    stats = QPStats()

    def _best(tried: list[tuple[Candidate, np.ndarray]]) -> tuple[np.ndarray, QPStats, SearchResult]:
        cand, alpha = min(tried, key=lambda t: t[0].lap_time_s)
        return alpha, stats, SearchResult(cand.method, [c for c, _ in tried])

    at_most = SHORTEST_MAX_QPS if method == "shortest" else 25 + SHORTEST_MAX_QPS + 2 + GOLDEN_ITER

    def done() -> None:
        if progress is not None:
            progress(stats.iterations, at_most)

    comp = Compromise(ref, lo, hi)
    tried: list[tuple[Candidate, np.ndarray]] = []

    def add(name: str, alpha: np.ndarray, weight: float | None = None) -> float:
        lap, length = evaluate(alpha)
        tried.append((Candidate(name, lap, length, weight), alpha))
        return lap

    if method == "shortest":
        alpha = shortest_alpha(comp, stats, done)
        lap, length = evaluate(alpha)
        return alpha, stats, SearchResult("shortest", [Candidate("shortest", lap, length)])
    add("centre line", comp.alpha_c)
    it_alpha, it_stats = solve_alpha(ref, lo, hi, "mincurv-iter")
    for key in ("iterations", "ipm_iterations", "osqp_iterations", "osqp_checked", "osqp_unconfirmed", "ipm_failed"):
        setattr(stats, key, getattr(stats, key) + getattr(it_stats, key))
    done()
    add("mincurv-iter", it_alpha)
    add("shortest", shortest_alpha(comp, stats, done))
    laps: dict[float, float] = {}
    alphas: dict[float, np.ndarray] = {}

    def at(logit: float) -> float:
        if logit not in laps:
            w = _weight(logit)
            alphas[logit] = comp.solve(w, stats)
            done()
            laps[logit] = add(f"w={w:.4g}", alphas[logit], w)
        return laps[logit]

    add("mincurv", comp.solve(1.0, stats), 1.0)
    done()
    if min(laps_of(tried, ("shortest", "mincurv"))) > (1.0 + SKIP_REFINE) * min(c.lap_time_s for c, _ in tried):
        return _best(tried)  # both ends of the compromise are well behind (race cars: mincurv-iter): no search
    a, b = BRACKET
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = b - ratio * (b - a), a + ratio * (b - a)
    for _ in range(GOLDEN_ITER):
        if at(x1) <= at(x2):
            b, x2 = x2, x1
            x1 = b - ratio * (b - a)
        else:
            a, x1 = x1, x2
            x2 = a + ratio * (b - a)
    return _best(tried)
