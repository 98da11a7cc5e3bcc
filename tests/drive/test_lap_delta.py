"""Distance along the race line, time profiles and the live delta (drive/lap_delta.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.lap_delta import LapDistance, LiveDelta, TimeProfile, plan_profile, unwrap_lap
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.track import Track

N = 400


def ring(radius_m: float = 20.0) -> Track:
    a = np.linspace(0, 2 * np.pi, N, endpoint=False)
    return Track("ring", np.column_stack([radius_m * np.cos(a), radius_m * np.sin(a)]), np.full(N, 3.0),
                 np.full(N, 3.0), True)


def line(radius_m: float, speed_mps: np.ndarray | float, shift_rad: float = 0.3) -> RaceLine:
    """A race line round the ring at ``radius_m``, its first point ``shift_rad`` past the start/finish line."""
    a = np.linspace(0, 2 * np.pi, N, endpoint=False) + shift_rad
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float), a.shape)
    return RaceLine(np.column_stack([radius_m * np.cos(a), radius_m * np.sin(a)]), v.copy(), True)


def test_distance_is_measured_from_where_the_line_crosses_the_start():
    dist = LapDistance(ring(), line(19.0, 4.0))
    d, lat = dist(np.array([[19.0, 0.0], [0.0, 21.0]]))
    assert min(d[0], dist.length_m - d[0]) < 1e-3  # on the line: 0 (or a hair short of a lap)
    assert d[1] == pytest.approx(dist.length_m / 4, rel=1e-3)  # a quarter of the way round
    assert lat[1] == pytest.approx(-2.0, abs=0.01)  # outside a counter-clockwise line: to its right


def test_the_plan_at_constant_speed_and_a_lap_pinned_at_its_ends():
    rl = line(19.0, 4.0)
    dist = LapDistance(ring(), rl)
    plan = plan_profile(rl, dist.start_m)
    assert plan.lap_time_s == pytest.approx(rl.lap_time_s(), rel=1e-12)
    assert plan.at(dist.length_m / 2) == pytest.approx(dist.length_m / 8, rel=1e-6)
    capped = plan_profile(rl, dist.start_m, cap_mps=2.0)
    assert capped.lap_time_s == pytest.approx(rl.lap_time_s(2.0), rel=1e-12)
    lap = TimeProfile.of_lap(np.array([1.0, 50.0, 100.0]), np.array([0.2, 10.0, 21.0]), 120.0, 24.0)
    assert lap.at(0.0) == 0.0 and lap.at(120.0) == 24.0 and float(lap.at(50.0)) == 10.0


def test_unwrap_counts_a_sample_behind_the_line_as_zero_and_past_the_end_as_the_lap():
    assert unwrap_lap(np.array([99.5, 0.5, 50.0, 99.0, 0.3]), 100.0).tolist() == [0.0, 0.5, 50.0, 99.0, 100.0]


def test_the_live_delta_against_the_best_lap_and_the_plan():
    track, rl = ring(), line(20.0, 4.0)
    frame = TrackFrame(track)
    laps, live = LapCounter(frame), LiveDelta(track, rl)
    length = frame.length_m
    speeds = [4.0, 5.0, 4.0]  # lap 2 faster: the best; lap 3 loses against it
    t, s, out = 0.0, 0.0, []
    for v in speeds:
        for _ in range(int(length / v / 0.02) + 1):
            t, s = t + 0.02, s + v * 0.02
            a = s / 20.0
            laps.update(t, 20 * math.cos(a), 20 * math.sin(a))
            out.append((laps.laps, live.update(t, 20 * math.cos(a), 20 * math.sin(a), laps)))
    assert laps.laps >= 2 and live.best is not None
    assert live.best.lap_time_s == pytest.approx(min(laps.lap_times_s[:2]))
    on_lap3 = [now for n, now in out if n == 2 and now.distance_m > length / 2]
    halfway = on_lap3[0]
    # at half a lap at 4 m/s against a best lap at 5 m/s: 0.5 * L * (1/4 - 1/5) lost; against a 4 m/s plan: none
    assert halfway.delta_best_s == pytest.approx(halfway.distance_m * (1 / 4 - 1 / 5), abs=0.05)
    assert halfway.delta_plan_s == pytest.approx(0.0, abs=0.05)


def test_the_tick_by_tick_look_up_is_the_full_projection():
    track = ring()
    dist = LapDistance(track, line(19.5, 4.0))
    a = np.arange(0.0, 4 * np.pi, 0.004)
    rng = np.random.default_rng(3)
    r = 20.0 + rng.normal(0.0, 0.5, len(a))
    pts = np.column_stack([r * np.cos(a), r * np.sin(a)])
    pts[700] += 15.0  # a jump: the full look-up again
    d, lat = dist(pts)
    one = np.array([dist.one(float(x), float(y)) for x, y in pts])
    gap = np.abs(one[:, 0] - d)
    assert np.minimum(gap, dist.length_m - gap).max() < 1e-9 and np.abs(one[:, 1] - lat).max() < 1e-9
