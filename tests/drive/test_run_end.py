"""When a run ends: the laps, --duration, the end of a replayed log, the time limit, the geofence at standstill."""

from __future__ import annotations

from av4ev_cli.drive.run_end import RunEnd


def test_the_laps_asked_for():
    end = RunEnd(laps=2, duration_s=None, end_s=None, lap_time_s=80.0)
    assert end(81.0, True, 1, False, 4.0) is None
    assert end(161.0, True, 2, False, 4.0) == "laps"
    assert end.limit_s == 2 * 2.0 * 80.0 + 60.0
    assert end(end.limit_s, False, 1, False, 4.0) == "time-limit"


def test_duration_wins_over_laps_and_the_log_ends_a_replay():
    end = RunEnd(laps=1, duration_s=10.0, end_s=None, lap_time_s=80.0)
    assert end(5.0, True, 3, False, 4.0) is None and end(10.0, False, 3, False, 4.0) == "duration"
    replay = RunEnd(laps=3, duration_s=None, end_s=42.5, lap_time_s=80.0)
    assert replay(42.48, False, 0, False, 1.0) is None and replay(42.5, False, 0, False, 1.0) == "end-of-log"
    shorter = RunEnd(laps=3, duration_s=20.0, end_s=42.5, lap_time_s=80.0)
    assert shorter.limit_s == 20.0 and shorter(20.0, False, 0, False, 1.0) == "duration"


def test_the_geofence_ends_the_run_after_2_s_standing_still():
    end = RunEnd(laps=3, duration_s=None, end_s=None, lap_time_s=80.0)
    assert end(10.0, False, 0, True, 1.0) is None  # still moving
    assert end(11.0, False, 0, True, 0.04) is None and end(13.0, False, 0, True, 0.0) is None
    assert end(13.02, False, 0, True, 0.0) == "geofence"  # over 2 s after it first stood still
