"""The run's score, kept each tick on the judged pose (the simulator's truth, else the EKF's): laps and
sector times, off-track events of the footprint, the cross-track error to the race line, and the trace
for the plot. Local ENU metres, seconds on the loop's clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from av4ev_cli.drive.geofence import OffTrackCounter, TrackFrame
from av4ev_cli.drive.lap_delta import LiveDelta
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.samples import GroundTruth
from av4ev_cli.drive.track_position import Placement
from av4ev_cli.polyline import EdgeDistance


@dataclass
class Trace:
    """Per-tick record for the plot and the metrics (truth when the backend has it)."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)
    xte_m: list[float] = field(default_factory=list)


class Score(NamedTuple):
    """One tick's: the cross-track error (m; NaN unless asked for, or without a pose), whether a lap ended,
    whether the tick was judged (it had a pose) and the lap rule's progress then (m; NaN without)."""

    xte_m: float
    lap_done: bool
    judged: bool = False
    progress_m: float = math.nan


class RunScore:
    """The counters over the track ``frame`` and the distance to ``line``."""

    def __init__(self, frame: TrackFrame, line: RaceLine, cap_mps: float | None = None) -> None:
        self.laps = LapCounter(frame)
        self.delta = LiveDelta(frame.track, line, cap_mps)  # the running lap's delta (``cap_mps``: the plan's cap)
        self.off_track = OffTrackCounter(frame)
        self.cross_track = EdgeDistance(line.xy_m, line.closed)  # cross-track error: distance to the line
        self.trace = Trace()

    def __call__(self, t_s: float, judged: GroundTruth, has_pose: bool, placement: Placement,
                 want_xte: bool) -> Score:
        """Feed a tick. ``has_pose``: False on the kart while it is not localised (nothing to judge);
        ``want_xte``: the log or the live view shows the cross-track error now (the trace's come at the end)."""
        xte_m, lap_done = math.nan, False
        if has_pose:
            self.off_track.feed(placement.footprint_outside_m)
            if want_xte:
                xte_m = self.cross_track.one(judged.x_m, judged.y_m)
            lap_done = self.laps.update_s(t_s, placement.progress_m)
            self.delta.update(t_s, judged.x_m, judged.y_m, self.laps)
        trace = self.trace
        trace.t_s.append(t_s)
        trace.x_m.append(judged.x_m if has_pose else math.nan)
        trace.y_m.append(judged.y_m if has_pose else math.nan)
        trace.speed_mps.append(judged.speed_mps)
        trace.xte_m.append(xte_m)
        return Score(xte_m, lap_done, has_pose, placement.progress_m if has_pose else math.nan)

    def fill_cross_track(self) -> np.ndarray:
        """``trace.xte_m`` for every tick with a pose (NaN without), in one vectorised query; returned too."""
        trace = self.trace
        xy = np.column_stack([trace.x_m, trace.y_m]).reshape(-1, 2)
        xte_m = np.full(len(xy), np.nan)
        ok = np.isfinite(xy).all(axis=1)
        if ok.any():
            xte_m[ok] = self.cross_track(xy[ok])
        trace.xte_m = xte_m.tolist()
        return xte_m
