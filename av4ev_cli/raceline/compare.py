"""Lines from anywhere on one track under one vehicle (``av4ev raceline compare``).

A line is read from a CSV (:func:`read_line`): the TUM trajectory export
(``# s_m; x_m; y_m; ...``, what ``optimize-raceline -o`` writes), a TUM
racetrack-database race line (``# x_m,y_m``) or the original stack's ``x,y,v``
rows (no header). Each is resampled evenly in arc length the way
``optimize-raceline`` treats a centre line (:func:`.preprocess.prepare`), then
gets the same curvature, speed profile and lap time (:func:`line_metrics`), so
lines from different tools are judged alike. Recorded speeds are ignored.

Margins are distances from the line's points to each edge polyline, less half
the vehicle width (negative: the vehicle's side is over that edge). A line
*leaves the track* where one of its points (the vehicle's centre) is outside
the edges: beyond the edge along the normal of the nearest centre-line node
and, on a closed track that does not cross itself, also outside the area
between the two closed edge polygons (both: where an inner edge computed from
the widths folds in a hairpin, the polygon test alone is wrong).
Sector times are for equal thirds of the centre line from the start line, the
line's points placed by their projection on the centre line.

Frame: the track's local ENU metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.polyline import EdgeDistance, points_in_polygon, segment_lengths
from av4ev_cli.raceline import LineMetrics, line_metrics, node_step_m
from av4ev_cli.raceline.line_csv import read_line_csv
from av4ev_cli.raceline.preprocess import Reference, crosses_itself, prepare
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle

N_SECTORS = 3
OUTSIDE_TOL_M = 1e-3  # a point this close to an edge still counts as on the track
WINDOW = 0.125  # lap fraction within which a point's projection on the centre line is looked for
CHUNK = 512


def read_line(path: Path) -> np.ndarray:
    """(M, 2) x_m, y_m of a line CSV (:func:`av4ev_cli.raceline.line_csv.read_line_csv`: TUM trajectory,
    TUM race line or ``x,y[,v]``). InputError naming the file and line for anything else."""
    return read_line_csv(path).xy_m


@dataclass
class Place:
    """Where on a line: its own arc length, the centre line's and the point."""

    s_m: float
    centerline_s_m: float
    x_m: float
    y_m: float

    def as_dict(self) -> dict[str, float]:
        return {"s_m": round(self.s_m, 2), "centerline_s_m": round(self.centerline_s_m, 2),
                "x_m": round(self.x_m, 3), "y_m": round(self.y_m, 3)}

    def text(self) -> str:
        return f"s = {self.centerline_s_m:.1f} m along the centre line ({self.x_m:.2f}, {self.y_m:.2f})"


@dataclass
class LineReport:
    """The figures of one line."""

    name: str
    metrics: LineMetrics
    sector_times_s: list[float]
    centerline_s_m: np.ndarray  # (N,) each node's place along the centre line (unwrapped, increasing)
    margin_left_m: float
    margin_left_at: Place
    margin_right_m: float
    margin_right_at: Place
    outside_at: Place | None  # first point outside the edges, None if the line stays on the track
    n_outside: int

    def as_dict(self) -> dict[str, Any]:
        m = self.metrics
        return {
            "name": self.name,
            "n_points": int(len(m.xy_m)),
            "length_m": round(m.length_m, 3),
            "lap_time_s": round(m.lap_time_s, 4),
            "sector_times_s": [round(t, 4) for t in self.sector_times_s],
            "kappa_sq_integral": round(m.kappa_sq_integral, 6),
            "max_abs_kappa": round(float(np.max(np.abs(m.kappa_radpm))), 6),
            "v_min_mps": round(float(m.v_mps.min()), 3),
            "v_max_reached_mps": round(float(m.v_mps.max()), 3),
            "min_margin_left_m": round(self.margin_left_m, 4),
            "min_margin_left_at": self.margin_left_at.as_dict(),
            "min_margin_right_m": round(self.margin_right_m, 4),
            "min_margin_right_at": self.margin_right_at.as_dict(),
            "leaves_track": self.outside_at is not None,
            "outside_at": None if self.outside_at is None else self.outside_at.as_dict(),
            "n_points_outside": self.n_outside,
        }


@dataclass
class Comparison:
    """Every line on one track, and the centre line for reference."""

    track: Track
    ref: Reference
    vehicle: Vehicle
    v_max_mps: float
    centerline: LineReport
    lines: list[LineReport]

    def summary(self) -> dict[str, Any]:
        return {"track": self.track.name, "vehicle": self.vehicle.name, "vehicle_width_m": self.vehicle.width_m,
                "max_speed_mps": self.v_max_mps, "closed": self.track.closed,
                "centerline": self.centerline.as_dict(), "lines": [ln.as_dict() for ln in self.lines],
                "leaves_track": [ln.name for ln in self.lines if ln.outside_at is not None]}


def _nearest_nodes(ref: Reference, pts: np.ndarray, frac: np.ndarray | None) -> np.ndarray:
    """Index of the nearest centre-line node of each point (within ``WINDOW`` of its lap fraction ``frac``)."""
    out = np.empty(len(pts), dtype=int)
    rf = ref.s_m / ref.length_m
    for k in range(0, len(pts), CHUNK):
        p = pts[k:k + CHUNK]
        d2 = ((p[:, None, :] - ref.xy_m[None, :, :]) ** 2).sum(-1)
        if frac is not None:
            df = np.abs(rf[None, :] - frac[k:k + CHUNK, None])
            if ref.closed:
                df = np.minimum(df, 1.0 - df)
            d2 = np.where(df <= WINDOW, d2, np.inf)
        out[k:k + CHUNK] = np.argmin(d2, axis=1)
    return out


def _project(ref: Reference, xy: np.ndarray, s_line: np.ndarray, length_line: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre-line place (unwrapped arc length, non-decreasing), nearest node and lateral offset of each point."""
    first = _nearest_nodes(ref, xy[:1], None)[0]
    frac = (ref.s_m[first] / ref.length_m + s_line / length_line) % 1.0
    if not ref.closed:
        frac = s_line / length_line
    j = _nearest_nodes(ref, xy, frac)
    rel = xy - ref.xy_m[j]
    nrm = ref.normals[j]
    along = rel[:, 0] * nrm[:, 1] - rel[:, 1] * nrm[:, 0]  # tangent = normal turned clockwise
    lateral = rel[:, 0] * nrm[:, 0] + rel[:, 1] * nrm[:, 1]
    s = ref.s_m[j] + np.clip(along, -ref.step_m, ref.step_m)
    if ref.closed:
        s = np.unwrap(s, period=ref.length_m)
    return np.maximum.accumulate(s), j, lateral


def _sector_times(s_c: np.ndarray, metrics: LineMetrics, ref: Reference) -> list[float]:
    """Times of equal thirds of the centre line from the start line (closed: wherever the line starts)."""
    v = metrics.v_mps
    v_sum = v + np.roll(v, -1) if ref.closed else v[:-1] + v[1:]
    t = np.concatenate([[0.0], np.cumsum(2.0 * metrics.ds_m / np.maximum(v_sum, 1e-9))])
    L = ref.length_m
    if ref.closed:
        lap = float(t[-1])
        u = np.concatenate([s_c, [s_c[0] + L]])
        u = np.maximum.accumulate(u)
        u2, t2 = np.concatenate([u, u[1:] + L]), np.concatenate([t, t[1:] + lap])
        start = math.ceil(u[0] / L - 1e-9) * L
    else:
        u2, t2, start = s_c, t, 0.0
    marks = start + L * np.arange(N_SECTORS + 1) / N_SECTORS
    times = np.interp(marks, u2, t2)
    return [float(x) for x in np.diff(times)]


def _place(metrics: LineMetrics, s_c: np.ndarray, ref: Reference, i: int) -> Place:
    return Place(float(metrics.s_m[i]), float(s_c[i] % ref.length_m if ref.closed else s_c[i]),
                 float(metrics.xy_m[i, 0]), float(metrics.xy_m[i, 1]))


def _outside(track: Track, ref: Reference, xy: np.ndarray, j: np.ndarray, lateral: np.ndarray) -> np.ndarray:
    """True where a point is outside the edges (the vehicle's centre off the track)."""
    left, right = track.edges()
    beyond = (lateral > ref.w_left_m[j] + OUTSIDE_TOL_M) | (lateral < -ref.w_right_m[j] - OUTSIDE_TOL_M)
    if track.closed and not crosses_itself(ref.xy_m, True):
        tol_ok = np.minimum(EdgeDistance(left, True)(xy), EdgeDistance(right, True)(xy)) <= OUTSIDE_TOL_M
        inside = np.empty(len(xy), dtype=bool)
        for k in range(0, len(xy), CHUNK):
            p = xy[k:k + CHUNK]
            inside[k:k + CHUNK] = points_in_polygon(p, left) != points_in_polygon(p, right)
        return ~inside & ~tol_ok & beyond  # both: an inner edge that folds in a hairpin fools the polygon test
    return beyond


def report_line(name: str, xy_m: np.ndarray, track: Track, ref: Reference, vehicle: Vehicle, v_max_mps: float,
                step_m: float | None, edges: tuple[EdgeDistance, EdgeDistance]) -> LineReport:
    """Resample ``xy_m`` evenly, then its lap, sectors, curvature and margins on ``track``."""
    xy = np.asarray(xy_m, float)
    if track.closed and len(xy) > 1 and math.hypot(*(xy[0] - xy[-1])) < 1e-3:
        xy = xy[:-1]  # the repeated closing point of a closed export
    if len(xy) >= 2:
        keep = np.concatenate([[True], segment_lengths(xy, False) > 1e-6])
        xy = xy[keep]  # repeated points
    line_track = Track(name, xy, np.ones(len(xy)), np.ones(len(xy)), track.closed)
    line_ref = prepare(line_track, node_step_m(line_track, step_m, "line"))
    m = line_metrics(line_ref.xy_m, line_ref.step_m, line_ref.closed, vehicle, v_max_mps)
    s_c, j, lateral = _project(ref, m.xy_m, m.s_m, m.length_m)
    half = vehicle.width_m / 2
    d_left, d_right = edges[0](m.xy_m) - half, edges[1](m.xy_m) - half
    out = _outside(track, ref, m.xy_m, j, lateral)
    d_left = np.where(out & (lateral > 0), -(d_left + 2 * half), d_left)  # over the edge: a negative margin
    d_right = np.where(out & (lateral <= 0), -(d_right + 2 * half), d_right)
    il, ir = int(np.argmin(d_left)), int(np.argmin(d_right))
    first_out = int(np.flatnonzero(out)[0]) if out.any() else None
    return LineReport(name, m, _sector_times(s_c, m, ref), s_c, float(d_left[il]), _place(m, s_c, ref, il),
                      float(d_right[ir]), _place(m, s_c, ref, ir),
                      None if first_out is None else _place(m, s_c, ref, first_out), int(out.sum()))


def compare_lines(track: Track, lines: list[tuple[str, np.ndarray]], vehicle: Vehicle,
                  max_speed_mps: float | None = None, step_m: float | None = None) -> Comparison:
    """Figures of every ``(name, xy_m)`` line on ``track`` under ``vehicle`` (InputError on ``step_m``,
    ``max_speed_mps`` or a line that cannot be resampled)."""
    if max_speed_mps is not None and not (math.isfinite(max_speed_mps) and max_speed_mps > 0):
        raise InputError(f"must be a finite number > 0, got {max_speed_mps}", "max_speed_mps")
    if step_m is not None and not (math.isfinite(step_m) and step_m > 0):
        raise InputError(f"must be a finite number > 0, got {step_m}", "step_m")
    v_max = vehicle.max_speed_mps if max_speed_mps is None else min(float(max_speed_mps), vehicle.max_speed_mps)
    ref = prepare(track, node_step_m(track, step_m))  # bounded: at most MAX_NODES nodes
    left, right = track.edges()
    edges = (EdgeDistance(left, track.closed), EdgeDistance(right, track.closed))
    centre = report_line("centre line", ref.xy_m, track, ref, vehicle, v_max, ref.step_m, edges)
    reports = []
    for name, xy in lines:
        try:
            reports.append(report_line(name, xy, track, ref, vehicle, v_max, step_m, edges))
        except InputError as exc:
            raise InputError(exc.detail, name if exc.where in (None, "", name) else exc.where) from None
    return Comparison(track, ref, vehicle, v_max, centre, reports)


def plot_comparison(cmp: Comparison, out: Path) -> None:
    """A plot of the track with every line (plan view) and speed against the centre line's distance.

    In the format of ``out``'s suffix (png, svg, pdf), written atomically (:func:`av4ev_cli.plotting.save_figure`;
    the caller ran ``check_plot`` first).
    """
    from av4ev_cli.plotting import _pyplot, draw_track, save_figure
    from av4ev_cli.polyline import loop

    plt = _pyplot()
    fig = plt.figure(figsize=(9, 10), dpi=110)
    grid = fig.add_gridspec(2, 1, height_ratios=[3, 1.2])
    ax = fig.add_subplot(grid[0])
    draw_track(ax, cmp.track)
    av = fig.add_subplot(grid[1])
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    closed = cmp.track.closed
    L = cmp.ref.length_m
    for k, rep in enumerate([cmp.centerline, *cmp.lines]):
        colour = "tab:blue" if k == 0 else colours[(k + 2) % len(colours)]
        m = rep.metrics
        label = f"{rep.name}: {m.lap_time_s:.2f} s, {m.length_m:.0f} m"
        if k > 0:
            xy = loop(m.xy_m, closed)
            ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.4, label=label)
            if rep.outside_at is not None:
                ax.plot(rep.outside_at.x_m, rep.outside_at.y_m, "x", color="red", ms=10, mew=2)
        s = rep.centerline_s_m
        s = s - (math.floor(s[0] / L + 1e-9) * L if closed else 0.0)
        order = np.argsort(s % L if closed else s)
        av.plot((s % L if closed else s)[order], m.v_mps[order], "-", color=colour, lw=0.9 if k == 0 else 1.2,
                label=label)
    for i in range(1, N_SECTORS):
        av.axvline(L * i / N_SECTORS, color="0.5", lw=0.8, ls=":")
    ax.set_title(f"{cmp.track.name}: lines under {cmp.vehicle.name}")
    ax.legend(loc="best", fontsize=7)
    av.set_xlabel("distance along the centre line [m] (sectors dotted)")
    av.set_ylabel("speed [m/s]")
    av.grid(True, alpha=0.4)
    av.legend(loc="best", fontsize=7)
    fig.tight_layout()
    save_figure(fig, out)
