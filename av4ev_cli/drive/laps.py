"""The lap rule: laps at the start/finish line and sector times, for ``drive`` and ``av4ev laps`` alike.

Progress is an arc length along the centre line: ``drive`` (and the analysis of its logs) takes the arc
length of the nearest centre-line point (:meth:`LapCounter.update`), the analysis of a GNSS recording the
exact projection (:meth:`TrackFrame.progress_m`); either goes to :meth:`LapCounter.update_s`. Progress is
unwrapped (a step of more than half a lap back over the line is a lap forward, on a closed track), and a
line is crossed when the unwrapped progress first passes it: the start/finish line at every whole lap, the
sector lines (:func:`sector_lines_m`: the track's ``sectors:`` block, else thirds) in between. A crossing
against the direction of travel is not counted, and neither is crossing forward again what was already
crossed (the kart must first win back what it reversed).

The first lap: a first position less than :data:`STANDING_START_M` past the line is a standing start, timed
from ``start_s`` (``drive``: the run's start); anywhere else the kart is on its *out-lap*, untimed, until it
first crosses the line. What follows the last crossing is the *in-lap* (:meth:`LapCounter.partial_laps`).

A crossing is timed at the first sample past the line, unless the samples either side are more than
``interpolate_over_s`` apart: then its time is interpolated on the progress between them (``drive``: only
over a gap; a GNSS recording, whose fixes come 0.1 s apart, always). Samples more than ``gap_s`` apart are
a gap, kept in :attr:`LapCounter.gaps` and marked on the laps they fall in. Times are seconds on the
samples' clock (the loop's, for ``drive``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.track import Track

N_SECTORS = 3  # drive's default: thirds of the centre line
STANDING_START_M = 5.0  # a first position at most this far past the line starts lap 1 at once
GAP_S = 0.5  # samples further apart than this: a gap (drive: also the only crossings interpolated)


def sector_lines_m(track: Track, n: int | None = None) -> tuple[float, ...]:
    """The sector lines (m along the centre line, after the start/finish line): ``n`` equal sectors when
    given, else the track's ``sectors:`` block, else :data:`N_SECTORS` equal ones."""
    if n is None and track.sectors_m is not None:
        return tuple(track.sectors_m)
    count = N_SECTORS if n is None else n
    length_m = track.length_m
    return tuple(length_m * j / count for j in range(1, count))


@dataclass(frozen=True)
class LapEvent:
    """A line crossed: ``start`` (timing of lap 1 starts: ``time_s`` is the out-lap's time, 0 for a standing
    start), ``sector`` (sector ``sector`` of lap ``lap`` ends; ``time_s`` its time) or ``lap`` (lap ``lap``
    ends, ``time_s`` its time; its last sector ended with it)."""

    kind: str
    t_s: float
    lap: int
    sector: int
    time_s: float
    interpolated: bool = False


@dataclass(frozen=True)
class PartialLap:
    """The out-lap (before the first crossing) or the in-lap (after the last one): from ``start_s`` to
    ``end_s`` (the first or last sample), untimed."""

    kind: str  # "out" or "in"
    start_s: float
    end_s: float


@dataclass
class LapCounter:
    """Laps and sectors over ``frame``; ``sectors_m`` the sector lines (default: :func:`sector_lines_m`)."""

    frame: TrackFrame
    start_s: float | None = 0.0  # when a standing start's lap 1 starts (None: at the first sample)
    sectors_m: Sequence[float] | None = None
    interpolate_over_s: float = GAP_S
    gap_s: float = GAP_S
    lap_times_s: list[float] = field(default_factory=list)
    sector_times_s: list[list[float]] = field(default_factory=list)
    events: list[LapEvent] = field(default_factory=list)
    gaps: list[tuple[float, float]] = field(default_factory=list)  # (from, to) s: samples this far apart
    lap_start_s: float | None = None  # the lap being timed started here (None: on the out-lap)
    first_s: float | None = None  # the first and the last sample
    last_s: float | None = None
    _wraps: int = 0  # whole laps the progress has wrapped past the line (-1: the first sample behind it)
    _s_m: float = 0.0  # the progress of the last sample
    _next: int = 0  # the next line to cross: index into the lines of every lap, one after another
    _sectors: list[float] = field(default_factory=list)
    _sector_start_s: float = 0.0

    def __post_init__(self) -> None:
        self._lines_m = sector_lines_m(self.frame.track) if self.sectors_m is None else tuple(self.sectors_m)

    @property
    def laps(self) -> int:
        return len(self.lap_times_s)

    @property
    def n_sectors(self) -> int:
        return len(self._lines_m) + 1

    @property
    def lap_in_progress(self) -> int:
        """The number of the lap under way: 0 on the out-lap, else the laps done + 1."""
        return 0 if self.lap_start_s is None else self.laps + 1

    def progress_m(self, x_m: float, y_m: float) -> float:
        """The arc length of the centre-line point nearest (x, y) (drive's progress)."""
        i, _ = self.frame.locate(np.array([[x_m, y_m]]))
        return float(self.frame.s[int(i[0])])

    def update(self, t_s: float, x_m: float, y_m: float) -> bool:
        """Feed a position; True if a lap was completed."""
        return self.update_s(t_s, self.progress_m(x_m, y_m))

    def _line(self, k: int) -> tuple[int, float]:
        """Line ``k`` as (wraps, progress m): the sector lines of each lap, then its finish (the next lap's 0)."""
        laps, j = divmod(k, self.n_sectors)
        return (laps + 1, 0.0) if j == self.n_sectors - 1 else (laps, self._lines_m[j])

    def _unwrapped_m(self, position: tuple[int, float]) -> float:
        return position[0] * self.frame.length_m + position[1]

    def _begin(self, t_s: float, s: float) -> None:
        """The first sample: a standing start times lap 1 from ``start_s``; anywhere else an out-lap."""
        self.first_s, self._s_m = t_s, s
        self._wraps = -1 if self.frame.track.closed and s > self.frame.length_m / 2 else 0
        if self._wraps == 0 and s < STANDING_START_M:
            start_s = t_s if self.start_s is None else self.start_s
            self._start(start_s, 0.0)
            while self._line(self._next) <= (0, s):  # a sector line behind a standing start
                self._cross(start_s, False)
        else:
            self._next = self.n_sectors * (self._wraps + 1) - 1  # the finish line ahead

    def _start(self, t_s: float, out_lap_s: float, interpolated: bool = False) -> None:
        """Timing starts (lap 1) at ``t_s``, after an out-lap of ``out_lap_s`` (0: a standing start)."""
        self.lap_start_s = self._sector_start_s = t_s
        self._sectors = []
        self.events.append(LapEvent("start", t_s, 1, 0, out_lap_s, interpolated))

    def update_s(self, t_s: float, s: float) -> bool:
        """Feed the progress (arc length, m) at ``t_s``; True if a lap was completed."""
        if self.last_s is None:
            self.last_s = t_s
            self._begin(t_s, s)
            return False
        prev_t, prev = self.last_s, (self._wraps, self._s_m)
        self.last_s, self._s_m = t_s, s
        length_m = self.frame.length_m
        if self.frame.track.closed and s - prev[1] < -length_m / 2:
            self._wraps += 1
        elif self.frame.track.closed and s - prev[1] > length_m / 2:
            self._wraps -= 1
        if t_s - prev_t > self.gap_s:
            self.gaps.append((prev_t, t_s))
        now = (self._wraps, s)
        step_m = self._unwrapped_m(now) - self._unwrapped_m(prev)
        interpolate = t_s - prev_t > self.interpolate_over_s and step_m > 0
        lap_done = False
        while self._line(self._next) <= now:
            into_m = self._unwrapped_m(self._line(self._next)) - self._unwrapped_m(prev)
            at_s = prev_t + min(max(into_m / step_m, 0.0), 1.0) * (t_s - prev_t) if interpolate else t_s
            lap_done |= self._cross(at_s, interpolate)
        return lap_done

    def _cross(self, t_s: float, interpolated: bool) -> bool:
        """Line ``_next`` crossed at ``t_s``: a sector, a lap, or the end of the out-lap; True for a lap."""
        finish = self._next % self.n_sectors == self.n_sectors - 1
        self._next += 1
        if self.lap_start_s is None:
            if finish:
                assert self.first_s is not None
                self._start(t_s, t_s - self.first_s, interpolated)
            return False
        lap = self.laps + 1
        self._sectors.append(t_s - self._sector_start_s)
        self._sector_start_s = t_s
        self.events.append(LapEvent("sector", t_s, lap, len(self._sectors), self._sectors[-1], interpolated))
        if not finish:
            return False
        self.lap_times_s.append(t_s - self.lap_start_s)
        self.sector_times_s.append(self._sectors)
        self.events.append(LapEvent("lap", t_s, lap, len(self._sectors), self.lap_times_s[-1], interpolated))
        self.lap_start_s = self._sector_start_s = t_s
        self._sectors = []
        return True

    def partial_laps(self) -> list[PartialLap]:
        """The out-lap (the samples before timing started) and the in-lap (those after the last line the laps
        ended at, or an unfinished lap 1); each only when it lasted."""
        if self.first_s is None or self.last_s is None:
            return []
        out: list[PartialLap] = []
        starts = [e for e in self.events if e.kind == "start"]
        if starts and starts[0].t_s > self.first_s:
            out.append(PartialLap("out", self.first_s, starts[0].t_s))
        elif not starts:
            return [PartialLap("out", self.first_s, self.last_s)]
        ends = [e.t_s for e in self.events if e.kind in ("lap", "start")]
        if self.last_s > ends[-1]:
            out.append(PartialLap("in", ends[-1], self.last_s))
        return out
