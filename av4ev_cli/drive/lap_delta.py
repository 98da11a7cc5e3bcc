"""Distance along the race line from the start/finish line, time-at-distance profiles and the delta time.

Laps are aligned by the distance along the *race line* (each pose projected onto its arc length, measured from
where the race line crosses the start/finish line), not by the distance each run drove. A lap's
:class:`TimeProfile` is its time since the lap started at each distance; the plan's comes from the race
line's speeds (each segment at the mean of its end speeds, as :meth:`RaceLine.lap_time_s`). The delta at a
distance is the lap's time there minus the reference's: positive is time lost, negative time gained; at the
finish it is the difference of the two lap times. :class:`LiveDelta` gives ``drive`` the running lap's
predicted delta against the best lap so far and against the plan. Local ENU metres, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.drive.arc_projection import ArcProjection
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.polyline import unit_tangents
from av4ev_cli.track import Track

WINDOW = 6  # segments either side of the last one searched for the next tick's point


class LapDistance:
    """Distance (m) along ``line`` from its start/finish crossing, and the lateral offset from it (m, left +)."""

    def __init__(self, track: Track, line: RaceLine) -> None:
        self.projection = ArcProjection(line.xy_m, line.closed)
        self.length_m = self.projection.length_m
        across = unit_tangents(track.xy_m, track.closed)[0]  # the start/finish line is crossed along it
        self.start_m = self.projection.crossing_m(track.xy_m[0], across)

        p = self.projection
        self._segments = list(zip(p.a[:, 0].tolist(), p.a[:, 1].tolist(), p.ab[:, 0].tolist(), p.ab[:, 1].tolist(),
                                  p.ab2.tolist(), p.s_m[:-1].tolist(), strict=True))
        self._hint: int | None = None

    def __call__(self, pts_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (K,) m in [0, length), lateral offset (K,) m) of points (K, 2)."""
        s_m, lateral_m, _ = self.projection.project(pts_m)
        return np.mod(s_m - self.start_m, self.length_m), lateral_m

    def one(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(distance m, lateral offset m) of one point, searched near the last one's segment (a tick moves the
        kart a few centimetres): pure Python over :data:`WINDOW` segments, the full look-up when it is not
        inside them (the first point, a jump)."""
        n = len(self._segments)
        if self._hint is not None:
            best = (math.inf, 0, 0.0, 0.0)
            for k in range(self._hint - WINDOW, self._hint + WINDOW + 1):
                j = k % n if self.projection.closed else min(max(k, 0), n - 1)
                ax, ay, bx, by, b2, _ = self._segments[j]
                u = min(max(((x_m - ax) * bx + (y_m - ay) * by) / b2, 0.0), 1.0)
                ox, oy = x_m - ax - u * bx, y_m - ay - u * by
                d2 = ox * ox + oy * oy
                if d2 < best[0]:
                    best = (d2, j, u, math.copysign(math.sqrt(d2), bx * oy - by * ox))
            _, j, u, lat = best
            if j != (self._hint - WINDOW) % n and j != (self._hint + WINDOW) % n:  # a minimum inside the window
                self._hint = j
                s = self._segments[j][5] + u * math.sqrt(self._segments[j][4])
                return (s - self.start_m) % self.length_m, lat
        s_arr, lat_arr, _ = self.projection.project(np.array([[x_m, y_m]]))
        self._hint = int(np.searchsorted(self.projection.s_m, s_arr[0], side="right") - 1) % n
        return float((s_arr[0] - self.start_m) % self.length_m), float(lat_arr[0])


def unwrap_lap(d_m: np.ndarray, length_m: float) -> np.ndarray:
    """Distances (K,) of one lap's samples in order, unwrapped past the lap's end and clipped to [0, length]:
    a sample just before the line at the start counts as 0, one just past it at the end as the full lap."""
    if len(d_m) == 0:
        return np.asarray(d_m, dtype=float)
    u = np.unwrap(np.asarray(d_m, dtype=float), period=length_m)
    u -= length_m * np.round(u[0] / length_m)  # the lap starts at the line
    return np.clip(u, 0.0, length_m)


@dataclass(frozen=True)
class TimeProfile:
    """The time (s) since the lap started at each distance (m) along the race line, both increasing."""

    d_m: np.ndarray
    t_s: np.ndarray

    @classmethod
    def of_lap(cls, d_m: np.ndarray, t_s: np.ndarray, length_m: float, lap_time_s: float) -> TimeProfile:
        """A lap's profile from its samples (unwrapped distances, times since its start), pinned to (0, 0) and
        (length, lap time) so that the delta at the finish is the difference of the lap times."""
        d = np.concatenate([[0.0], np.maximum.accumulate(np.clip(d_m, 0.0, length_m)), [length_m]])
        t = np.concatenate([[0.0], np.clip(t_s, 0.0, lap_time_s), [lap_time_s]])
        keep = np.concatenate([[True], np.diff(d) > 1e-9])
        keep[-1] = True
        d, t = d[keep], t[keep]
        if len(d) > 1 and d[-1] - d[-2] <= 1e-9:
            d, t = np.delete(d, -2), np.delete(t, -2)
        return cls(d, np.maximum.accumulate(t))

    @property
    def lap_time_s(self) -> float:
        return float(self.t_s[-1])

    def at(self, d_m: np.ndarray | float) -> np.ndarray:
        """The time (s) at distances ``d_m`` (m)."""
        return np.interp(d_m, self.d_m, self.t_s)


def plan_profile(line: RaceLine, start_m: float, cap_mps: float | None = None) -> TimeProfile:
    """The plan's time at distance: the race line's speeds (capped at ``cap_mps``) from its start/finish
    crossing ``start_m`` (m along the line) round to it again."""
    v = line.v_mps if cap_mps is None else np.minimum(line.v_mps, cap_mps)
    v_next = np.roll(v, -1) if line.closed else v[1:]
    v_seg = np.maximum(0.5 * ((v if line.closed else v[:-1]) + v_next), 1e-3)
    ds = line.ds_m
    s_vertex = np.concatenate([[0.0], np.cumsum(ds)])
    t_vertex = np.concatenate([[0.0], np.cumsum(ds / v_seg)])
    length_m, lap_s = float(s_vertex[-1]), float(t_vertex[-1])
    t_start = float(np.interp(start_m, s_vertex, t_vertex))
    d = np.concatenate([s_vertex - start_m, s_vertex + length_m - start_m])
    t = np.concatenate([t_vertex - t_start, t_vertex + lap_s - t_start])
    inside = (d > 0.0) & (d < length_m)
    return TimeProfile(np.concatenate([[0.0], d[inside], [length_m]]), np.concatenate([[0.0], t[inside], [lap_s]]))


@dataclass(slots=True)
class DeltaNow:
    """One tick's: the distance along the race line into the lap (m), the lateral offset from it (m) and the
    predicted delta (s) against the best lap so far and against the plan (NaN: none yet, or on the out-lap)."""

    distance_m: float = math.nan
    lateral_m: float = math.nan
    delta_best_s: float = math.nan
    delta_plan_s: float = math.nan


@dataclass
class LiveDelta:
    """The running lap's predicted delta, tick by tick, for ``drive`` (the lap rule is ``laps``'s)."""

    track: Track
    line: RaceLine
    cap_mps: float | None = None
    best: TimeProfile | None = None
    now: DeltaNow = field(default_factory=DeltaNow)
    _d: list[float] = field(default_factory=list)  # the running lap's distances (m, unwrapped) and times (s)
    _t: list[float] = field(default_factory=list)
    _laps: int = 0
    _raw_m: float = math.nan  # the last tick's distance in [0, length)
    _into_m: float = math.nan  # the running lap's distance so far (m, unwrapped)

    def __post_init__(self) -> None:
        self.distance = LapDistance(self.track, self.line)
        self.plan = plan_profile(self.line, self.distance.start_m, self.cap_mps)

    def update(self, t_s: float, x_m: float, y_m: float, laps: LapCounter) -> DeltaNow:
        """Feed the judged pose after ``laps`` took it; the delta now."""
        raw_m, lat_m = self.distance.one(x_m, y_m)
        length_m = self.distance.length_m
        if laps.laps > self._laps:  # a lap ended: its profile, the best so far
            self._laps = laps.laps
            lap_s = laps.lap_times_s[-1]
            profile = TimeProfile.of_lap(np.array(self._d), np.array(self._t), length_m, lap_s)
            if self.best is None or lap_s < self.best.lap_time_s:
                self.best = profile
            self._d, self._t, self._into_m = [], [], math.nan
        start = laps.lap_start_s
        if start is None:
            self._raw_m = raw_m
            self.now = DeltaNow(math.nan, lat_m)
            return self.now
        if math.isnan(self._into_m):  # the lap starts at the line: just before it is 0, just past it a little
            self._into_m = raw_m if raw_m < length_m / 2 else raw_m - length_m
        else:
            self._into_m += (raw_m - self._raw_m + length_m / 2) % length_m - length_m / 2
        self._raw_m = raw_m
        into = min(max(self._into_m, 0.0), length_m)
        elapsed = t_s - start
        self._d.append(into)
        self._t.append(elapsed)
        best = math.nan if self.best is None else elapsed - float(self.best.at(into))
        self.now = DeltaNow(into, lat_m, best, elapsed - float(self.plan.at(into)))
        return self.now
