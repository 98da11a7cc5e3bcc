"""Minimum-curvature race line, velocity profile and lap time (``av4ev optimize-raceline``).

One entry point, :func:`optimize`. Stages, one module each:

* :mod:`.preprocess` -- checks, smoothing spline, even resampling, offset bounds;
* :mod:`.spline` -- the banded cubic-spline maps and the node curvature;
* :mod:`.mincurv` -- the sparse QP and its Gauss-Newton iteration;
* :mod:`.ipm`, :mod:`.banded` -- its interior-point solver and banded KKT solves (OSQP confirms);
* :mod:`.velocity` -- forward-backward speed profile and exact lap time;
* :mod:`.export`, :mod:`.plot` -- files and pictures.

Frame: local ENU metres (x east, y north); yaw counter-clockwise from east.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.polyline import EdgeDistance, segment_lengths
from av4ev_cli.raceline.fastest import SEARCH_METHODS, SearchResult, search_alpha
from av4ev_cli.raceline.mincurv import METHODS as MINCURV_METHODS
from av4ev_cli.raceline.mincurv import QPStats, race_nodes, solve_alpha
from av4ev_cli.raceline.preprocess import (
    Reference,
    alpha_bounds,
    check_input,
    crosses_itself,
    default_step_m,
    prepare,
    tighten_bounds,
)
from av4ev_cli.raceline.spline import curvature, node_curvature, spline_derivatives
from av4ev_cli.raceline.velocity import lap_time_s, velocity_profile
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle

METHODS = ("fastest", *MINCURV_METHODS, "shortest")  # fastest, shortest: raceline/fastest.py
DEFAULT_METHOD = "fastest"
DEFAULT_MARGIN_M = 0.3
MAX_NODES = 40_000  # about a minute of solving here (Spa at 0.25 m: 28,000 nodes, 55 s); finer is refused
MIN_STEP_FRACTION = 20.0  # the step may be as fine as 1/20 of the median spacing of the input points

__all__ = ["DEFAULT_MARGIN_M", "DEFAULT_METHOD", "METHODS", "RacelineResult", "default_step_m", "line_metrics",
           "node_step_m", "optimize"]


@dataclass
class LineMetrics:
    """Geometry and speed of a line through nodes (closed lines wrap)."""

    xy_m: np.ndarray  # (N, 2)
    s_m: np.ndarray  # (N,) arc length at the nodes (chords)
    ds_m: np.ndarray  # (N,) closed / (N-1,) open: segment lengths
    yaw_rad: np.ndarray  # (N,) heading, CCW from east
    kappa_radpm: np.ndarray  # (N,) signed curvature, + left
    v_mps: np.ndarray  # (N,)
    ax_mps2: np.ndarray  # (N,) constant acceleration of the segment starting at each node
    length_m: float
    lap_time_s: float
    kappa_sq_integral: float  # integral of kappa^2 ds (trapezoid, split where the curvature jumps)


def line_metrics(xy_m: np.ndarray, h_m: float, closed: bool, vehicle: Vehicle, v_max_mps: float) -> LineMetrics:
    """Curvature at the nodes ``xy_m`` (spline of parameter step ``h_m``, limited), speed profile and lap time.

    The curvature is the spline's without its ringing at jumps (:func:`.spline.node_curvature`);
    yaw is the spline's tangent. ``kappa_sq_integral`` integrates kappa^2 over each segment
    with the same split between its two ends as the speed profile (trapezoid where smooth).
    """
    d1, d2 = spline_derivatives(xy_m, h_m, closed)
    kappa, split = node_curvature(xy_m, curvature(d1, d2), closed)
    yaw = np.arctan2(d1[:, 1], d1[:, 0])
    ds = segment_lengths(xy_m, closed)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    length = float(s[-1])
    v, ax = velocity_profile(kappa, ds, vehicle, v_max_mps, closed, split=split)
    k2 = kappa**2
    k2_next = np.roll(k2, -1) if closed else k2[1:]
    k2_here = k2 if closed else k2[:-1]
    integral = float(np.sum((split * k2_here + (1.0 - split) * k2_next) * ds))
    return LineMetrics(xy_m, s[: len(xy_m)], ds, yaw, kappa, v, ax, length, lap_time_s(v, ds, closed), integral)


@dataclass
class RacelineResult:
    """The optimised race line and everything the command reports."""

    track: Track
    ref: Reference
    alpha_m: np.ndarray  # (N,) offsets along the reference's left normals
    line: LineMetrics
    centerline: LineMetrics
    method: str
    margin_m: float
    half_width_m: float
    v_max_mps: float
    min_margin_m: float  # smallest distance to either boundary, less half the vehicle width
    stats: QPStats
    times_s: dict[str, float] = field(default_factory=dict)
    search: SearchResult | None = None  # shortest/fastest: what was selected and tried

    @property
    def solve_time_s(self) -> float:
        return float(sum(self.times_s.values()))

    def xyv(self) -> np.ndarray:
        """(N, 3) x_m, y_m, v_mps."""
        return np.column_stack([self.line.xy_m, self.line.v_mps])

    def summary(self) -> dict[str, Any]:
        """The JSON summary (units in key names)."""
        ln, cl = self.line, self.centerline
        return {
            "track": self.track.name,
            "method": self.method,
            "step_m": round(self.ref.step_m, 4),
            "n_points": int(len(ln.xy_m)),
            "closed": self.ref.closed,
            "length_m": round(ln.length_m, 3),
            "lap_time_s": round(ln.lap_time_s, 4),
            "max_abs_kappa": round(float(np.max(np.abs(ln.kappa_radpm))), 6),
            "kappa_sq_integral": round(ln.kappa_sq_integral, 6),
            "min_margin_m": round(self.min_margin_m, 4),
            "margin_m": self.margin_m,
            "vehicle_width_m": 2 * self.half_width_m,
            "max_speed_mps": self.v_max_mps,
            "v_min_mps": round(float(ln.v_mps.min()), 3),
            "v_max_reached_mps": round(float(ln.v_mps.max()), 3),
            "iterations": self.stats.iterations,
            "ipm_iterations": self.stats.ipm_iterations,
            "osqp_iterations": self.stats.osqp_iterations,
            "osqp_checked": self.stats.osqp_checked,
            "osqp_unconfirmed": self.stats.osqp_unconfirmed,
            "ipm_failed": self.stats.ipm_failed,
            "solve_time_s": round(self.solve_time_s, 4),
            "stage_times_s": {k: round(v, 4) for k, v in self.times_s.items()},
            "centerline_length_m": round(cl.length_m, 3),
            "centerline_lap_time_s": round(cl.lap_time_s, 4),
            "centerline_kappa_sq_integral": round(cl.kappa_sq_integral, 6),
            **(self.search.summary() if self.search is not None else {}),
        }


def _check_params(method: str, margin_m: float, max_speed_mps: float | None, step_m: float | None) -> None:
    """InputError naming the parameter (``method``, ``margin_m``, ``max_speed_mps``, ``step_m``) that is bad."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}", "method")
    if not (margin_m >= 0 and math.isfinite(margin_m)):
        raise InputError(f"must be a finite number >= 0, got {margin_m}", "margin_m")
    if max_speed_mps is not None and not (math.isfinite(max_speed_mps) and max_speed_mps > 0):
        raise InputError(f"must be a finite number > 0, got {max_speed_mps}", "max_speed_mps")
    if step_m is not None and not (math.isfinite(step_m) and step_m > 0):
        raise InputError(f"must be a finite number > 0, got {step_m}", "step_m")


def node_step_m(track: Track, step_m: float | None, what: str = "track") -> float:
    """The node spacing to use: ``step_m`` or the default, refused (InputError on ``step_m``) if the track
    (or the line, ``what``) cannot support it.

    Too coarse: fewer than 20 nodes. Too fine: below ``1 / MIN_STEP_FRACTION`` of the
    median input spacing (detail the input does not have), or more than ``MAX_NODES``
    nodes (about a minute of solving).
    """
    step = default_step_m(track.length_m) if step_m is None else float(step_m)
    length = track.length_m
    if step > length / 20:
        raise InputError(f"step {step:g} m is too coarse for a {length:.0f} m {what} (at most {length / 20:.1f} m)",
                         "step_m")
    spacing = float(np.median(segment_lengths(track.xy_m, track.closed)))
    finest = max(spacing / MIN_STEP_FRACTION, length / MAX_NODES)
    if step < finest * (1 - 1e-9):
        why = (f"the input points are {spacing:.3g} m apart (median), and a step below 1/{MIN_STEP_FRACTION:g} of "
               "that adds no detail" if finest > length / MAX_NODES else
               f"{length / step:.0f} nodes, at most {MAX_NODES} (over a minute of solving)")
        raise InputError(f"step {step:g} m is too fine for this {length:.0f} m {what}: {why}; use at least "
                         f"{math.ceil(finest * 1000) / 1000:g} m", "step_m")
    return step


def _offset_bounds(track: Track, ref: Reference, half_m: float, margin_m: float
                   ) -> tuple[np.ndarray, np.ndarray, EdgeDistance, EdgeDistance, np.ndarray | None]:
    """Offset bounds that keep the vehicle ``margin_m`` inside both edges; the edge distances and the
    nodes' lap fractions (a figure-of-eight: only the edges of the same branch count) for the final check."""
    where = str(track.path) if track.path else track.name
    lo, hi = alpha_bounds(ref, half_m, margin_m, where)
    left, right = track.edges()
    d_left, d_right = EdgeDistance(left, track.closed), EdgeDistance(right, track.closed)
    frac = ref.s_m / ref.length_m if crosses_itself(ref.xy_m, ref.closed) else None  # within 1/8 lap
    lo, hi = tighten_bounds(ref, lo, hi, d_left, d_right, half_m + margin_m, where, frac=frac)
    return lo, hi, d_left, d_right, frac


def optimize(track: Track, vehicle: Vehicle, step_m: float | None = None, method: str = DEFAULT_METHOD,
             margin_m: float = DEFAULT_MARGIN_M, max_speed_mps: float | None = None,
             progress: Callable[[int, int], None] | None = None) -> RacelineResult:
    """Minimum-curvature race line of ``track`` for ``vehicle``, with its speed profile.

    ``step_m``: node spacing (default from the track length); ``margin_m``: kept
    clear between the vehicle's side and the edge; ``max_speed_mps``: cap below
    the vehicle's own; ``progress(qps_done, qps_at_most)``: called after each QP
    (:meth:`Environment.progress <av4ev_cli.cli.env.Environment.progress>` can show it).
    InputError on bad input (naming the parameter), WorkFailed if the solver fails.
    """
    _check_params(method, margin_m, max_speed_mps, step_m)
    v_max = vehicle.max_speed_mps if max_speed_mps is None else min(float(max_speed_mps), vehicle.max_speed_mps)
    t0 = time.perf_counter()
    check_input(track)  # too few points, gaps, kinks: said before anything about the step
    ref = prepare(track, node_step_m(track, step_m))
    half = vehicle.width_m / 2
    lo, hi, d_left, d_right, frac = _offset_bounds(track, ref, half, margin_m)
    t1 = time.perf_counter()
    search = None
    if method in SEARCH_METHODS:
        def evaluate(a: np.ndarray) -> tuple[float, float]:
            m = line_metrics(race_nodes(ref, a), ref.step_m, ref.closed, vehicle, v_max)
            return m.lap_time_s, m.length_m
        alpha, stats, search = search_alpha(ref, lo, hi, method, evaluate, progress=progress)
    else:
        alpha, stats = solve_alpha(ref, lo, hi, method, progress=progress)
    t2 = time.perf_counter()
    xy = race_nodes(ref, alpha)
    line = line_metrics(xy, ref.step_m, ref.closed, vehicle, v_max)
    t3 = time.perf_counter()
    centre = line_metrics(ref.xy_m, ref.step_m, ref.closed, vehicle, v_max)
    times = {"preprocess_s": t1 - t0, "qp_s": t2 - t1, "velocity_s": t3 - t2}
    return RacelineResult(track, ref, alpha, line, centre, method, float(margin_m), half, float(v_max),
                          _min_clearance_m(xy, d_left, d_right, frac, half + margin_m) - half, stats, times,
                          search)


def _min_clearance_m(xy_m: np.ndarray, d_left: EdgeDistance, d_right: EdgeDistance, frac: np.ndarray | None,
                     near_m: float) -> float:
    """Smallest distance (m) from the points to either edge, searched cheaply up to about ``near_m``."""
    cap = 2.0 * near_m + 1.0
    d = float(np.minimum(d_left(xy_m, frac, cap_m=cap), d_right(xy_m, frac, cap_m=cap)).min())
    if d >= cap:  # nowhere near an edge: the exact figure
        d = float(np.minimum(d_left(xy_m, frac), d_right(xy_m, frac)).min())
    return d

