"""Whether a race line fits a track: the one check behind ``drive`` (which refuses a line that does not fit)
and ``preflight``'s "race line" row.

A line fits when it is closed like the track, every point leaves at least half the kart's width inside the
nearer edge, it passes within 10 m of the start line, and it runs the track's way: its progress along the
centre line, summed over the line, is forwards (a line driven against the track's direction sums to about
minus a lap). A line closer to an edge than optimize-raceline's margin fits, with a warning.
Positions are the track's local ENU metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.errors import InputError
from av4ev_cli.track import Track

START_NEAR_M = 10.0  # the line's nearest point to the start line, at most


@dataclass(frozen=True)
class LineFit:
    """``status`` PASS, WARN or FAIL; ``detail`` the figure; ``limit`` what fits; ``hint`` what to do."""

    status: Literal["PASS", "WARN", "FAIL"]
    detail: str
    limit: str
    hint: str = ""


def _progress_m(frame: TrackFrame, xy_m: np.ndarray, closed: bool) -> float:
    """The line's progress along the centre line (m, the track's direction +), each step wrapped on a loop."""
    i, _ = frame.locate(xy_m)
    s_m = frame.s[i]
    steps = np.diff(np.append(s_m, s_m[0]) if closed else s_m)
    if frame.track.closed:
        half = frame.length_m / 2
        steps = (steps + half) % frame.length_m - half
    return float(steps.sum())


def race_line_fit(track: Track, xy_m: np.ndarray, closed: bool, half_width_m: float) -> LineFit:
    """How the race line ``xy_m`` (N, 2), in driving order, fits ``track`` for a kart ``2 * half_width_m`` wide."""
    from av4ev_cli.raceline import DEFAULT_MARGIN_M

    lim = f"closed, ≥ {half_width_m:.2f} + {DEFAULT_MARGIN_M:g} m inside the edges"
    xy = np.asarray(xy_m, dtype=float)
    if track.closed:
        seg = np.hypot(*np.diff(xy, axis=0).T)
        gap = float(np.hypot(*(xy[-1] - xy[0])))
        if not closed or gap > max(3 * float(np.median(seg)), 1.0):
            return LineFit("FAIL", f"open (gap {gap:.1f} m)", lim,
                           "the race line does not close on this closed track: export it again with optimize-raceline")
    frame = TrackFrame(track)
    clearance = float(-np.max(frame.outside_m(xy))) - half_width_m  # body's distance inside the nearer edge
    start = float(np.min(np.hypot(*(xy - track.xy_m[0]).T)))
    if clearance < 0:
        return LineFit("FAIL", f"{-clearance:.2f} m outside", lim,
                       "the race line leaves this track: is it for this track (--track)? Optimise it again")
    if start > START_NEAR_M:
        return LineFit("FAIL", f"{start:.0f} m from the start line", lim,
                       "the race line does not pass the start line: it belongs to another track or origin")
    progress = _progress_m(frame, xy, closed)
    if progress < 0:
        return LineFit("FAIL", f"against the track's direction ({-progress:.0f} m backwards along it)", lim,
                       "the race line runs the wrong way round: reverse it, or optimise it again for this track")
    if clearance < DEFAULT_MARGIN_M - 0.05:
        return LineFit("WARN", f"clearance {clearance:.2f} m", lim,
                       "the race line runs closer to an edge than optimize-raceline's margin")
    return LineFit("PASS", f"clearance {clearance:.2f} m", lim)


def refuse_misfit(track: Track, xy_m: np.ndarray, closed: bool, half_width_m: float, where: str) -> None:
    """InputError (exit 2, one line) when the race line does not fit the track (a FAIL of :func:`race_line_fit`)."""
    fit = race_line_fit(track, xy_m, closed, half_width_m)
    if fit.status == "FAIL":
        raise InputError(f"the race line does not fit the track: {fit.detail}; {fit.hint}", where)
