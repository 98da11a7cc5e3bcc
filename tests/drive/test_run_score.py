"""The run's score: off-track events and laps on the judged pose, the cross-track error when asked for and
for every tick at the end, and nothing judged without a pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.run_score import RunScore
from av4ev_cli.drive.track_position import Placement
from av4ev_cli.sim.kinematic_kart import KartState
from av4ev_cli.track import Track


def ring() -> tuple[TrackFrame, RaceLine]:
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    xy = np.column_stack([20 * np.cos(a), 20 * np.sin(a)])
    track = Track("ring", xy, np.full(400, 3.0), np.full(400, 3.0), True)
    return TrackFrame(track), RaceLine.from_xyv(np.column_stack([xy, np.full(400, 3.0)]), True)


def test_off_track_events_and_laps_come_from_the_placement():
    frame, line = ring()
    score = RunScore(frame, line)
    length = frame.length_m
    ticks = [(0.0, -0.5, 0.01 * length), (10.0, 0.2, 0.5 * length), (20.0, -0.1, 0.9 * length),
             (30.0, 0.3, 0.05 * length)]
    done = [score(t, KartState(20.0, 0.0, 0.0), True, Placement(out, -1.0, s), False).lap_done for t, out, s in ticks]
    assert done == [False, False, False, True]
    # ticks 10 s apart are gaps: the line (at 1.0 of a lap, between 0.9 and 1.05) is crossed 2/3 into the last
    assert score.laps.lap_times_s == [pytest.approx(20.0 + 10.0 * 0.1 / 0.15)] and len(score.laps.gaps) == 3
    assert score.off_track.events == 2 and score.off_track.max_outside_m == pytest.approx(0.3)


def test_cross_track_error_only_when_asked_and_for_all_at_the_end():
    frame, line = ring()
    score = RunScore(frame, line)
    on_line, off_line = KartState(20.0, 0.0, 0.0), KartState(0.0, 21.0, 0.0)
    inside = Placement(-1.0, -1.0, 0.0)
    assert math.isnan(score(0.0, on_line, True, inside, False).xte_m)
    assert score(0.02, off_line, True, inside, True).xte_m == pytest.approx(1.0, abs=0.01)
    score(0.04, on_line, False, inside, True)  # no pose (the kart not localised): nothing judged
    xte = score.fill_cross_track()
    assert xte[0] == pytest.approx(0.0, abs=1e-9) and xte[1] == pytest.approx(1.0, abs=0.01) and math.isnan(xte[2])
    assert score.trace.xte_m[1] == xte[1] and math.isnan(score.trace.x_m[2])
    assert score.trace.t_s == [0.0, 0.02, 0.04] and score.off_track.events == 0
