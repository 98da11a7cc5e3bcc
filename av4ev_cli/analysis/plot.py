"""``av4ev laps --plot``: one page for the pits (matplotlib, Agg, imported here only).

Two track maps (the lap coloured by speed, and by time gained or lost against the reference), speed
against distance along the race line with the plan's profile, delta against distance, lateral offset from
the race line with the edges, and the lap table. Sector lines marked on every panel; units on every axis.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.analysis.analyse import Analysis
from av4ev_cli.analysis.lap_table import Course, Lap
from av4ev_cli.analysis.report import delta_s

RATE_M = 10.0  # the delta map's colour: time lost over this distance
MAX_LAPS = 6  # laps drawn in the traces: one run's best and those after it; several runs' best laps


def chosen_laps(result: Analysis) -> list[Lap]:
    """The laps the page shows: the best lap of each run; of a single run up to :data:`MAX_LAPS` of its laps."""
    if len(result.runs) > 1:
        return [r.best for r in result.runs]
    laps = result.runs[0].laps
    if len(laps) <= MAX_LAPS:
        return laps
    best = result.runs[0].best
    return [best, *[lap for lap in laps if lap is not best][-(MAX_LAPS - 1):]]


def _label(lap: Lap, several: bool) -> str:
    run = f"{Path(lap.source).name} " if several else ""
    return f"{run}lap {lap.number} ({lap.lap_time_s:.2f} s)"


def sector_distances_m(course: Course) -> np.ndarray:
    """The sector lines as distances (m) along the race line from the start/finish line."""
    if not course.lines_m:
        return np.zeros(0)
    xy = np.vstack([course.track.xy_m, course.track.xy_m[:1]])
    s = np.concatenate([course.track.s_m, [course.track.length_m]])
    pts = np.column_stack([np.interp(course.lines_m, s, xy[:, 0]), np.interp(course.lines_m, s, xy[:, 1])])
    return course.distance(pts)[0]


def _map(ax: Any, fig: Any, course: Course, lap: Lap, values: np.ndarray, title: str, unit: str, cmap: str,
         centred: bool) -> None:
    """The track with ``lap`` drawn as points coloured by ``values``."""
    from av4ev_cli.plotting import draw_track

    draw_track(ax, course.track)
    ok = np.isfinite(values)
    lim = float(np.nanmax(np.abs(values[ok]))) if ok.any() else 1.0
    kw = {"vmin": -lim, "vmax": lim} if centred else {}
    sc = ax.scatter(lap.x_m[ok], lap.y_m[ok], c=values[ok], s=6, cmap=cmap, zorder=3, **kw)
    fig.colorbar(sc, ax=ax, shrink=0.75, label=unit)
    xy = np.vstack([course.track.xy_m, course.track.xy_m[:1]])
    s = np.concatenate([course.track.s_m, [course.track.length_m]])
    for j, at in enumerate(course.lines_m):
        x, y = np.interp(at, s, xy[:, 0]), np.interp(at, s, xy[:, 1])
        ax.annotate(f"S{j + 2}", (x, y), fontsize=9, weight="bold", color="purple", zorder=4)
        ax.plot([x], [y], "|", color="purple", ms=14, mew=2, zorder=4)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")


def delta_rate(lap: Lap, result: Analysis) -> np.ndarray:
    """How fast the lap loses time against the reference (s per :data:`RATE_M` of distance), smoothed over
    that distance: red where it loses, blue where it gains."""
    grid = np.arange(0.0, result.course.distance.length_m + RATE_M / 2, RATE_M / 4)
    ref = result.reference.profile
    delta = lap.profile.at(grid) - ref.at(grid)
    rate = np.gradient(delta, grid) * RATE_M
    kernel = np.ones(4) / 4
    return np.interp(lap.d_m, grid, np.convolve(rate, kernel, mode="same"))


def _mark_sectors(ax: Any, sectors_m: np.ndarray) -> None:
    for j, d in enumerate(sectors_m):
        ax.axvline(d, color="purple", lw=0.8, ls="--")
        ax.text(d, 1.0, f" S{j + 2}", transform=ax.get_xaxis_transform(), color="purple", fontsize=8, va="top")


def _plan_speed(course: Course) -> tuple[np.ndarray, np.ndarray]:
    """The plan's speed (m/s) against distance (m) from the start/finish line, in order."""
    line = course.line
    s = np.concatenate([[0.0], np.cumsum(line.ds_m)])[: line.n]
    d = np.mod(s - course.distance.start_m, course.distance.length_m)
    v = line.v_mps if course.cap_mps is None else np.minimum(line.v_mps, course.cap_mps)
    order = np.argsort(d)
    return d[order], v[order]


def _traces(axes: tuple[Any, Any, Any], result: Analysis, laps: list[Lap], sectors_m: np.ndarray) -> None:
    """Speed, delta and lateral offset against distance along the race line."""
    ax_v, ax_d, ax_l = axes
    course, several = result.course, len(result.runs) > 1
    d_plan, v_plan = _plan_speed(course)
    ax_v.plot(d_plan, v_plan, color="k", lw=1.2, ls=":", label="plan")
    for lap in laps:
        label = _label(lap, several)
        ax_v.plot(lap.d_m, lap.speed_mps, lw=1, label=label)
        ax_d.plot(lap.d_m, delta_s(lap, result.reference), lw=1, label=label)
        ax_l.plot(lap.d_m, lap.lateral_m, lw=1, label=label)
    d_edge, left, right = _edges(course)
    ax_l.fill_between(d_edge, left, left + 1.0, color="0.8", label="outside the edges")
    ax_l.fill_between(d_edge, right - 1.0, right, color="0.8")
    ax_l.plot(d_edge, left, color="0.3", lw=0.8)
    ax_l.plot(d_edge, right, color="0.3", lw=0.8)
    ax_d.axhline(0.0, color="k", lw=0.6)
    ax_v.set_ylabel("speed [m/s]")
    ax_d.set_ylabel(f"delta [s] vs {result.reference.keys['kind']} (+ slower)")
    ax_l.set_ylabel("offset from race line [m] (left +)")
    for ax, title in ((ax_v, "speed, with the plan's profile"), (ax_d, f"delta against {result.reference.label}"),
                      (ax_l, "lateral offset, and the edges")):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("distance along the race line [m]")
        ax.set_xlim(0.0, course.distance.length_m)
        ax.grid(alpha=0.3)
        _mark_sectors(ax, sectors_m)
        ax.legend(fontsize=7, loc="lower right")


def _edges(course: Course) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance (m), left edge, right edge) relative to the race line (m, left +), at the race line's points."""
    xy = course.line.xy_m
    d, _ = course.distance(xy)
    i, lat = course.frame.locate(xy)
    left, right = course.frame.w_left[i] - lat, -(course.frame.w_right[i] + lat)
    order = np.argsort(d)
    return d[order], left[order], right[order]


def _table(ax: Any, result: Analysis) -> None:
    """The lap times as text: each run's laps and sectors, best and theoretical best, the plan."""
    ax.axis("off")
    lines = [f"track {result.course.track.name}: race line's predicted lap {result.course.plan.lap_time_s:.2f} s; "
             f"delta against {result.reference.label}"]
    for run in result.keys["runs"]:
        lines.append(f"{Path(run['source']).name}: best lap {run['best_lap']} {run['best_lap_time_s']:.2f} s, "
                     f"theoretical best {run['theoretical_best_s']:.2f} s")
        for lap in run["laps"][:8]:
            sectors = " ".join(f"{v:6.2f}{'*' if b else ' '}" for v, b in zip(lap["sector_times_s"],
                                                                              lap["best_sectors"], strict=True))
            lines.append(f"  lap {lap['lap']:2d}  {lap['lap_time_s']:7.2f} s  delta {lap['delta_s']:+6.2f} s  "
                         f"sectors {sectors}")
    ax.text(0.0, 1.0, "\n".join(lines[:16]), family="monospace", fontsize=8, va="top", transform=ax.transAxes)


def plot_laps(path: Path, result: Analysis) -> None:
    """Write the page to ``path`` (.png, .svg or .pdf), atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from av4ev_cli.plotting import save_figure

    laps = chosen_laps(result)
    sectors_m = sector_distances_m(result.course)
    fig = plt.figure(figsize=(18, 11), layout="constrained")
    gs = fig.add_gridspec(3, 3, width_ratios=[1, 1, 1.4])
    ax_speed_map, ax_delta_map = fig.add_subplot(gs[0:2, 0]), fig.add_subplot(gs[0:2, 1])
    fast = min(laps, key=lambda lap: lap.lap_time_s)
    ref = result.reference.keys
    others = [lap for lap in laps if (lap.source, lap.number) != (ref.get("source"), ref.get("lap"))]
    shown = max(others or laps, key=lambda lap: lap.lap_time_s)  # the lap with the most to gain
    _map(ax_speed_map, fig, result.course, fast, fast.speed_mps,
         f"speed: {_label(fast, len(result.runs) > 1)}", "speed [m/s]", "viridis", False)
    _map(ax_delta_map, fig, result.course, shown, delta_rate(shown, result),
         f"where time is lost (red) or gained (blue): {_label(shown, len(result.runs) > 1)}",
         f"time lost per {RATE_M:g} m [s] (- gained)", "coolwarm", True)
    _traces((fig.add_subplot(gs[0, 2]), fig.add_subplot(gs[1, 2]), fig.add_subplot(gs[2, 2])), result, laps,
            sectors_m)
    _table(fig.add_subplot(gs[2, 0:2]), result)
    fig.suptitle(f"av4ev laps: {', '.join(Path(r.trace.where).name for r in result.runs)}", fontsize=12)
    save_figure(fig, path)
