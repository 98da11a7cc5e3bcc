"""The drive targets on the simulator as assertions (slow: about a minute). Marked ``slow``: the default run
leaves them out; run them with ``python -m pytest -m slow`` (.ci/run does). The figures: bench_drive.py.

Pursuit runs with the default kd = 0.02 s (the paper's 1.0 per 50 Hz tick, docs/drive.md); with kd = 1.0
per second it leaves the track (the known gap, asserted as such below so that a change shows up).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from av4ev_cli.drive.drive_config import DriveConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_drive import drive  # noqa: E402

pytestmark = pytest.mark.slow


def test_the_default_kd_is_the_papers_gain_per_tick():
    cfg = DriveConfig()
    assert cfg.pursuit.kd == pytest.approx(1.0 / cfg.pursuit.rate_hz)


def test_pursuit_three_laps_on_track_within_the_profile():
    s = drive("pursuit", 3, log=False)
    assert s["laps_completed"] == 3 and s["off_track_events"] == 0 and s["stops"] == []
    assert s["rms_cross_track_error_m"] <= 0.15
    for lap in s["lap_times_s"]:
        assert abs(lap / s["raceline_lap_time_s"] - 1.0) <= 0.05


def test_pursuit_with_the_literal_kd_is_the_known_gap():
    s = drive("pursuit", 1, overrides={"pursuit.kd": 1.0}, log=False)
    assert s["laps_completed"] == 1 and s["rms_cross_track_error_m"] > 0.15 and s["off_track_events"] > 0


def test_reactive_three_laps_on_track():
    s = drive("reactive", 3, log=False)
    assert s["laps_completed"] == 3 and s["off_track_events"] == 0 and s["stops"] == []


def test_gnss_dropout_stops_within_half_a_second_and_drives_on():
    s = drive("pursuit", 1, ("gnss-dropout@30:2",), duration=45.0, log=False)
    assert [x["reason"] for x in s["stops"]] == ["gnss-stale"]
    assert 30.4 <= s["stops"][0]["t_s"] <= 30.9  # last fix at 29.9 s, stale from 30.4 s


def test_camera_freeze_stops_reactive():
    s = drive("reactive", 1, ("camera-freeze@10:1",), duration=15.0, log=False)
    assert s["stops"] and s["stops"][0]["reason"] == "camera-stale"
