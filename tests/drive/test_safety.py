"""Watchdog ages, resume after fresh data, deadlines, latches, the hard cap; geofence and footprint; laps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import DriveConfig, SafetyConfig, load_drive_config
from av4ev_cli.drive.geofence import OffTrackCounter, TrackFrame, footprint, geofence_breached
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.watchdog import Command, Watchdog, cap_speed, stop_command
from av4ev_cli.errors import InputError
from av4ev_cli.track import Track

REPO = Path(__file__).resolve().parents[2]


def ring(r=20.0, n=400, w=3.0) -> Track:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return Track("ring", np.column_stack([r * np.cos(a), r * np.sin(a)]), np.full(n, w), np.full(n, w), True)


def test_stale_gnss_stops_and_resumes_after_one_second_of_fresh_data():
    dog = Watchdog(SafetyConfig(), ("gnss", "mcs"))
    t = 0.0
    for k in range(100):  # 2 s of good data
        t = k * 0.02
        dog.seen("gnss", t)
        dog.seen("mcs", t)
        assert dog.update(t) == (False, [])
    stop_t = None
    for k in range(100, 300):  # GNSS silent
        t = k * 0.02
        dog.seen("mcs", t)
        stopped, causes = dog.update(t)
        if stopped and stop_t is None:
            stop_t = t
            assert causes == ["gnss-stale"]
    assert stop_t is not None and 0.5 < stop_t - 1.98 <= 0.5 + 0.021
    resumed = None
    for k in range(300, 500):
        t = k * 0.02
        dog.seen("gnss", t)
        dog.seen("mcs", t)
        stopped, _ = dog.update(t)
        if not stopped and resumed is None:
            resumed = t
    assert resumed == pytest.approx(6.0 + 1.0, abs=0.03)


def test_deadlines_and_latches():
    dog = Watchdog(SafetyConfig(), ())
    for _ in range(4):
        dog.deadline(True)
    assert dog.update(0.0) == (False, [])
    dog.deadline(True)
    assert dog.update(0.0)[1] == ["deadlines"]
    dog.deadline(False)
    dog.latch("geofence", 1.0)
    assert dog.update(5.0) == (True, ["geofence"])


def test_stop_holds_the_steering_and_the_cap_is_last():
    assert stop_command(12.0) == Command(12.0, 0.0)
    assert cap_speed(Command(3.0, 9.0), 2.5) == Command(3.0, 2.5)
    assert cap_speed(Command(math.nan, math.nan), 2.5) == Command(0.0, 0.0)
    assert cap_speed(Command(0.0, -9.0), 2.5).speed_mps == -2.5


def test_geofence_and_footprint():
    fr = TrackFrame(ring())
    assert not geofence_breached(fr, 20.0, 0.0, 1.0)
    assert not geofence_breached(fr, 23.5, 0.0, 1.0)
    assert geofence_breached(fr, 24.5, 0.0, 1.0)
    c = footprint(0.0, 0.0, 0.0, 2.0, 1.2, 0.3)
    assert c[:, 0].max() == pytest.approx(1.7) and c[:, 0].min() == pytest.approx(-0.3)
    assert c[:, 1].max() == pytest.approx(0.6)
    off = OffTrackCounter(fr)
    heading_north = math.pi / 2
    assert not off(footprint(20.0, 0.0, heading_north, 2.0, 1.2, 0.3))
    assert off(footprint(22.6, 0.0, heading_north, 2.0, 1.2, 0.3))  # right... outer side past 23 m
    assert off(footprint(22.7, 0.0, heading_north, 2.0, 1.2, 0.3))
    off(footprint(20.0, 0.0, heading_north, 2.0, 1.2, 0.3))
    off(footprint(22.7, 0.0, heading_north, 2.0, 1.2, 0.3))
    assert off.events == 2


def test_laps_and_sectors_on_a_ring():
    tr = ring(r=10.0)
    laps = LapCounter(TrackFrame(tr))
    t = 0.0
    for k in range(1, 2 * 628 + 10):  # 0.1 m steps at 1 m/s (0.1 s), a little over two laps
        a = k * 0.01
        t = k * 0.1
        laps.update(t, 10 * math.cos(a), 10 * math.sin(a))
    assert laps.laps == 2
    assert laps.lap_times_s[1] == pytest.approx(62.8, abs=0.3)
    assert len(laps.sector_times_s[1]) == 3
    assert sum(laps.sector_times_s[1]) == pytest.approx(laps.lap_times_s[1])
    assert laps.sector_times_s[1][0] == pytest.approx(62.8 / 3, abs=0.3)


def test_config_defaults_file_and_overrides(tmp_path):
    cfg = DriveConfig()
    assert (cfg.pursuit.lmin_m, cfg.pursuit.lmax_m, cfg.pursuit.vmax_mps, cfg.pursuit.kp, cfg.pursuit.kd) == (
        2.0, 5.0, 5.0, 2.0, 0.02)
    assert (cfg.ftg.eps_m, cfg.ftg.vmin_mps, cfg.ftg.vmax_mps, cfg.ftg.deltamax_rad) == (2.5, 2.0, 5.0, 1.0)
    assert (cfg.ekf.gate_position, cfg.ekf.gate_heading, cfg.ekf.dt0_s) == (9.21, 6.63, 0.02)
    assert load_drive_config(REPO / "configs" / "drive.yaml") == cfg  # the shipped file is the defaults
    p = tmp_path / "c.yaml"
    p.write_text("pursuit: {kp: 1.5}\n")
    assert load_drive_config(p).pursuit.kp == 1.5
    p.write_text("pursuit: {kpp: 1.5}\n")
    with pytest.raises(InputError, match="pursuit.kpp: unknown field"):
        load_drive_config(p)
    assert cfg.with_overrides({"ftg.eps_m": 3.0}).ftg.eps_m == 3.0
    with pytest.raises(InputError, match="ftg.eps_m"):
        cfg.with_overrides({"ftg.eps_m": -1.0})
