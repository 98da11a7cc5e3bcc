"""A run's laps by drive's lap rule (:class:`av4ev_cli.drive.laps.LapCounter`), each aligned on the distance
along the race line, with its figures: sectors, speeds, distance from the race line, edge margin, off-track
events, watchdog stops, time profile; the best lap and the theoretical best (the sum of the best sectors).

A drive log's laps are fed the progress drive computed each tick (``/lap/delta``) and timed at the tick past
the line, as drive times them; a GNSS recording's, the exact projection of each fix on the centre line,
every crossing interpolated between the fixes either side. Local ENU metres, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.analysis.runs import RunTrace
from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.lap_delta import LapDistance, TimeProfile, plan_profile, unwrap_lap
from av4ev_cli.drive.laps import GAP_S, LapCounter, PartialLap, sector_lines_m
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.errors import WorkFailed
from av4ev_cli.track import Track

WRONG_TRACK_M = 30.0  # positions this far (median) outside the edges: another track, or another origin


@dataclass
class Course:
    """The track, its race line and how laps are cut and aligned on it; ``cap_mps`` caps the plan's speeds."""

    track: Track
    line: RaceLine
    sectors_m: tuple[float, ...] | None = None  # None: the track's sectors: block, else thirds (drive's)
    cap_mps: float | None = None

    def __post_init__(self) -> None:
        self.frame = TrackFrame(self.track)
        self.distance = LapDistance(self.track, self.line)
        self.plan = plan_profile(self.line, self.distance.start_m, self.cap_mps)
        self.lines_m = sector_lines_m(self.track) if self.sectors_m is None else tuple(self.sectors_m)

    @property
    def n_sectors(self) -> int:
        return len(self.lines_m) + 1


@dataclass
class Lap:
    """One timed lap: its times, its samples (distance along the race line, time into the lap, position,
    speed, lateral offset from the race line, margin inside the nearer edge) and its figures."""

    source: str
    number: int
    start_s: float
    lap_time_s: float
    sector_times_s: list[float]
    interpolated: bool
    gaps_s: list[tuple[float, float]]
    d_m: np.ndarray
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    speed_mps: np.ndarray
    lateral_m: np.ndarray
    margin_m: np.ndarray
    profile: TimeProfile
    stops: int = 0

    def figures(self) -> dict[str, float | int | None]:
        """Top and minimum speed (m/s), RMS and maximum distance from the race line (m), the least margin
        inside the edges (m; negative: outside) and where (m along the race line), off-track events."""
        speed = self.speed_mps[np.isfinite(self.speed_mps)]
        lat = np.abs(self.lateral_m)
        k = int(np.argmin(self.margin_m)) if len(self.margin_m) else None
        outside = self.margin_m < 0
        events = int(np.count_nonzero(outside[1:] & ~outside[:-1]) + (1 if len(outside) and outside[0] else 0))
        return {"top_speed_mps": _r(speed.max()) if len(speed) else None,
                "min_speed_mps": _r(speed.min()) if len(speed) else None,
                "rms_offset_m": _r(math.sqrt(float(np.mean(lat**2)))) if len(lat) else None,
                "max_offset_m": _r(lat.max()) if len(lat) else None,
                "least_margin_m": None if k is None else _r(self.margin_m[k]),
                "least_margin_at_m": None if k is None else round(float(self.d_m[k]), 1),
                "off_track_events": events, "watchdog_stops": self.stops}


def _r(v: float, digits: int = 3) -> float:
    return round(float(v), digits)


@dataclass
class RunLaps:
    """A run's timed laps, its out- and in-lap, and the counter that cut them."""

    trace: RunTrace
    laps: list[Lap]
    partial: list[PartialLap]
    counter: LapCounter
    n_sectors: int
    notes: list[str] = field(default_factory=list)

    @property
    def best(self) -> Lap:
        return min(self.laps, key=lambda lap: lap.lap_time_s)

    def best_sectors_s(self) -> list[float]:
        """The best time of each sector over the run's laps."""
        full = [lap.sector_times_s for lap in self.laps if len(lap.sector_times_s) == self.n_sectors]
        return [min(s[j] for s in full) for j in range(self.n_sectors)] if full else []

    def theoretical_best_s(self) -> float | None:
        """The sum of the best sectors; never slower than the best lap (its sectors are among them)."""
        best = self.best_sectors_s()
        return math.fsum(best) if best else None


def _progress(trace: RunTrace, frame: TrackFrame, pts: np.ndarray) -> np.ndarray:
    """The lap rule's input without drive's own (``/lap/delta``): drive's rule (the nearest centre-line point)
    on an older drive log, else the exact projection on the centre line (a GNSS recording)."""
    if len(pts) == 0:
        return np.zeros(0)
    if trace.drive_rule:
        return frame.s[frame.locate(pts)[0]]
    return frame.progress_m(pts)


def count_laps(trace: RunTrace, course: Course) -> LapCounter:
    """``trace`` through drive's lap rule: a drive log timed from the loop's start and at the tick past each
    line, a recording from its first fix and interpolated at every line."""
    pts = np.column_stack([trace.x_m, trace.y_m])
    ok = np.isfinite(pts).all(axis=1)
    progress = trace.progress_m[ok] if trace.progress_m is not None else _progress(trace, course.frame, pts[ok])
    counter = LapCounter(course.frame, start_s=0.0 if trace.drive_rule else None, sectors_m=course.lines_m,
                         interpolate_over_s=GAP_S if trace.drive_rule else 0.0)
    update = counter.update_s
    for t, s in zip(trace.t_s[ok].tolist(), progress.tolist(), strict=True):
        update(t, s)
    return counter


def split_laps(trace: RunTrace, course: Course) -> RunLaps:
    """The run's laps; WorkFailed (exit 1) saying what it saw when there is none."""
    counter = count_laps(trace, course)
    pts = np.column_stack([trace.x_m, trace.y_m])
    ok = np.isfinite(pts).all(axis=1)
    if counter.laps == 0:
        raise WorkFailed(no_lap_reason(trace, course, pts[ok], counter))
    dist, lateral = course.distance(pts[ok])
    margin = -course.frame.outside_m(pts[ok])
    t, speed = trace.t_s[ok], trace.speed_mps[ok]
    laps = []
    for ev in (e for e in counter.events if e.kind == "lap"):
        start = ev.t_s - ev.time_s
        inside = (t >= start) & (t <= ev.t_s)
        d = unwrap_lap(dist[inside], course.distance.length_m)
        into = t[inside] - start
        laps.append(Lap(trace.where, ev.lap, start, ev.time_s, counter.sector_times_s[ev.lap - 1],
                        _over_gap(counter, ev.lap, start), [g for g in counter.gaps if g[1] > start and g[0] < ev.t_s],
                        d, into,
                        pts[ok][inside, 0], pts[ok][inside, 1], speed[inside], lateral[inside], margin[inside],
                        TimeProfile.of_lap(d, into, course.distance.length_m, ev.time_s),
                        sum(1 for s, _ in trace.stops if start <= s < ev.t_s)))
    return RunLaps(trace, laps, counter.partial_laps(), counter, course.n_sectors)


def _over_gap(counter: LapCounter, lap: int, start_s: float) -> bool:
    """True when one of the lap's lines (its start, sectors, finish) was crossed inside a gap: timed by
    interpolation between the samples either side."""
    times = [start_s, *(e.t_s for e in counter.events if e.lap == lap and e.kind in ("sector", "lap"))]
    return any(a < t < b for a, b in counter.gaps for t in times)


def no_lap_reason(trace: RunTrace, course: Course, pts: np.ndarray, counter: LapCounter) -> str:
    """Why no lap was timed, in one line: no fix, the wrong track (how far from it), never crossed the line."""
    where, name = trace.where, course.track.name
    if len(pts) == 0:
        return f"{where}: no lap: no position ({trace.seen})"
    outside = course.frame.outside_m(pts)
    far = float(np.median(outside))
    if far > WRONG_TRACK_M:
        how_far = f"{far / 1000:.0f} km" if far > 10_000 else f"{far:.0f} m"
        return (f"{where}: no lap: the positions are {how_far} (median) outside {name}'s edges: the wrong track, "
                "or a recording from elsewhere? (give its --track)")
    span = float(trace.t_s[-1] - trace.t_s[0]) if len(trace.t_s) else 0.0
    started = "timing started but no lap was finished" if counter.lap_start_s is not None else \
        "never crossed the start/finish line going forward"
    cut = "" if trace.warning is None else f"; {trace.warning.removeprefix(where + ': ')}"
    return f"{where}: no lap: {started} ({trace.seen} over {span:.1f} s on {name}){cut}"
