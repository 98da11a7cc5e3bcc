"""The lap rule (drive/laps.py), which drive and av4ev laps share: standing start or out-lap, the in-lap,
crossings against the direction of travel, gaps timed by interpolation, the track's own sector lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.laps import LapCounter, sector_lines_m
from av4ev_cli.track import Track

RADIUS_M = 20.0
LENGTH_M = 2 * math.pi * RADIUS_M  # nearly: the centre line is a 400-gon


def ring(sectors_m: tuple[float, ...] | None = None) -> Track:
    """A circle of 20 m radius driven counter-clockwise, the start/finish line at (20, 0)."""
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    return Track("ring", np.column_stack([RADIUS_M * np.cos(a), RADIUS_M * np.sin(a)]), np.full(400, 3.0),
                 np.full(400, 3.0), True, sectors_m=sectors_m)


def on_line(frame: TrackFrame, s_m: np.ndarray) -> np.ndarray:
    """Points (K, 2) on the centre line at the unwrapped arc lengths ``s_m``."""
    xy = np.vstack([frame.xy, frame.xy[:1]])
    s = np.concatenate([frame.s, [frame.length_m]])
    along = np.mod(s_m, frame.length_m)
    return np.column_stack([np.interp(along, s, xy[:, 0]), np.interp(along, s, xy[:, 1])])


def drive_round(laps: LapCounter, t_s: np.ndarray, s_m: np.ndarray) -> None:
    """Feed the exact progress of points on the centre line at the unwrapped arc lengths ``s_m`` at ``t_s``."""
    frame = laps.frame
    for t, s in zip(t_s, frame.progress_m(on_line(frame, s_m)), strict=True):
        laps.update_s(float(t), float(s))


def test_thirds_by_default_and_the_tracks_own_lines():
    length = ring().length_m
    assert sector_lines_m(ring()) == (length / 3, 2 * length / 3)
    assert sector_lines_m(ring(), 4) == pytest.approx((length / 4, length / 2, 3 * length / 4))
    assert sector_lines_m(ring((30.0, 60.0, 100.0))) == (30.0, 60.0, 100.0)
    assert sector_lines_m(ring((30.0, 60.0, 100.0)), 3) == (length / 3, 2 * length / 3)


def test_a_standing_start_times_lap_one_from_the_start_and_sectors_add_up():
    frame = TrackFrame(ring((30.0, 60.0, 100.0)))
    laps = LapCounter(frame, start_s=0.0, interpolate_over_s=0.0)
    t = np.arange(0.0, 70.0, 0.1)
    drive_round(laps, t, 1.0 + 4.0 * t)  # 1 m past the line at 4 m/s, 0.1 s apart
    length = frame.length_m
    assert laps.laps == 2 and laps.lap_times_s[0] == pytest.approx((length - 1.0) / 4.0, abs=1e-9)
    assert laps.lap_times_s[1] == pytest.approx(length / 4.0, abs=1e-9)
    assert laps.sector_times_s[1] == pytest.approx([30 / 4, 30 / 4, 40 / 4, (length - 100) / 4], abs=1e-9)
    assert sum(laps.sector_times_s[1]) == pytest.approx(laps.lap_times_s[1], abs=1e-12)
    assert [p.kind for p in laps.partial_laps()] == ["in"]  # what follows the second lap's end


def test_anywhere_else_the_first_lap_is_an_out_lap():
    frame = TrackFrame(ring())
    laps = LapCounter(frame, start_s=0.0)
    t = np.arange(0.0, 80.0, 0.02)
    drive_round(laps, t, 50.0 + 4.0 * t)  # starts 50 m into the lap
    length = frame.length_m
    starts = [e for e in laps.events if e.kind == "start"]
    assert len(starts) == 1 and starts[0].t_s == pytest.approx((length - 50.0) / 4.0, abs=0.02)
    assert laps.laps == 1 and laps.lap_times_s[0] == pytest.approx(length / 4.0, abs=0.02)
    out, inlap = laps.partial_laps()
    assert (out.kind, out.start_s, out.end_s) == ("out", 0.0, starts[0].t_s)
    assert inlap.kind == "in" and inlap.end_s == pytest.approx(t[-1])
    behind = LapCounter(frame, start_s=0.0)  # 2 m behind the line: timing starts when it is crossed
    drive_round(behind, t[:100], -2.0 + 4.0 * t[:100])
    assert [e.kind for e in behind.events] == ["start"] and behind.events[0].t_s == pytest.approx(0.5, abs=0.025)


def test_a_crossing_against_the_direction_of_travel_is_not_counted():
    frame = TrackFrame(ring())
    laps = LapCounter(frame, start_s=0.0)
    length = frame.length_m
    # a lap, 10 m on, back 20 m over the line, forward again and round once more
    s = np.concatenate([np.arange(1.0, length + 10.0, 0.1), np.arange(length + 10.0, length - 10.0, -0.1),
                        np.arange(length - 10.0, 2 * length + 5.0, 0.1)])
    drive_round(laps, np.arange(len(s)) * 0.025, s)
    assert laps.laps == 2  # not 3: the line crossed back and forward again is not a lap
    lap_events = [e for e in laps.events if e.kind == "lap"]
    assert [e.lap for e in lap_events] == [1, 2]
    assert len(laps.sector_times_s[1]) == 3  # and no sector line counted twice


def test_a_gap_across_the_line_is_timed_by_interpolation_and_marked():
    frame = TrackFrame(ring())
    laps = LapCounter(frame, start_s=0.0)  # drive's rule: samples 0.1 s apart timed at the sample
    length = frame.length_m
    t = np.arange(0.0, 90.0, 0.1)
    keep = ~((t > 30.05) & (t < 32.0)) & ~((t > 50.05) & (t < 51.0))  # 2 s without fixes across the line, 1 s
    drive_round(laps, t[keep], 1.0 + 4.0 * t[keep])  # the line at (length - 1) / 4 = 31.2 s
    assert [(round(a, 1), round(b, 1)) for a, b in laps.gaps] == [(30.0, 32.0), (50.0, 51.0)]
    end = next(e for e in laps.events if e.kind == "lap")
    assert end.interpolated and end.t_s == pytest.approx((length - 1.0) / 4.0, abs=1e-3)  # not the next fix's
    sectors = [e for e in laps.events if e.kind == "sector"]
    assert not sectors[0].interpolated  # a fix 0.1 s apart: at the fix


def test_drive_ticks_are_timed_at_the_tick_past_the_line():
    frame = TrackFrame(ring())
    laps = LapCounter(frame)
    for k in range(1, 2 * 1257 + 30):  # 0.1 m steps at 5 m/s (0.02 s)
        laps.update(k * 0.02, RADIUS_M * math.cos(k * 0.005), RADIUS_M * math.sin(k * 0.005))
    assert laps.laps == 2 and all(round(v / 0.02, 6).is_integer() for v in laps.lap_times_s)
    assert not any(e.interpolated for e in laps.events)
