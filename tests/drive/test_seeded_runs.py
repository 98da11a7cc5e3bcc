"""The same seed gives the same run: figures held from main before the device layer and the staged loop
(issue 18, commit cac5d8e), so a refactor of the drive's edge cannot change what the kart does.

Each case is ``av4ev drive ... --json`` in-process; the summary's figures and the log's message count per
topic must match what that commit printed to the last digit, but for ``/scene``: it gained the static scene (the
edges and race line) once a second of loop time in issue 22 item 2 (pursuit 40 s: 387 + 40; reactive 20 s: 1 + 20),
and the new channels of issue 19: ``/lap`` (lap and sector completions) and ``/lap/delta`` (every judged tick).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus

FIGURES = ("ended", "laps_completed", "lap_times_s", "sector_times_s", "off_track_events", "max_outside_m",
           "max_cross_track_error_m", "rms_cross_track_error_m", "stops", "sim_time_s", "raceline_lap_time_s",
           "footprint_m")
FOOTPRINT = {"length_m": 2.0, "width_m": 1.32, "rear_overhang_m": 0.35}

CASES = {
    "pursuit-3-laps": (
        ["--mode", "pursuit", "--laps", "3", "--max-speed", "5", "--seed", "7"],
        {"ended": "laps", "laps_completed": 3, "lap_times_s": [81.92, 81.56, 81.54],
         "sector_times_s": [[28.34, 26.88, 26.7], [27.96, 26.9, 26.7], [27.96, 26.9, 26.68]], "off_track_events": 0,
         "max_outside_m": 0.0, "max_cross_track_error_m": 0.2982, "rms_cross_track_error_m": 0.1143, "stops": [],
         "sim_time_s": 245.02, "raceline_lap_time_s": 81.609, "footprint_m": FOOTPRINT},
        None),
    "reactive-3-laps": (
        ["--mode", "reactive", "--laps", "3", "--max-speed", "5", "--seed", "7"],
        {"ended": "laps", "laps_completed": 3, "lap_times_s": [98.366, 97.932, 97.932],
         "sector_times_s": [[31.433, 34.133, 32.8], [31.0, 34.1, 32.833], [31.0, 34.133, 32.8]],
         "off_track_events": 0, "max_outside_m": 0.0, "max_cross_track_error_m": 3.74,
         "rms_cross_track_error_m": 2.2778, "stops": [], "sim_time_s": 294.23, "raceline_lap_time_s": 81.609,
         "footprint_m": FOOTPRINT},
        None),
    "pursuit-faults": (
        ["--mode", "pursuit", "--seed", "3", "--duration", "40", "--sim-fault", "gnss-dropout@20:2",
         "--sim-fault", "imu-bias@25:0.05", "--sim-fault", "mcs-silent@33:1"],
        {"ended": "duration", "laps_completed": 0, "lap_times_s": [], "sector_times_s": [], "off_track_events": 0,
         "max_outside_m": 0.0, "max_cross_track_error_m": 0.4459, "rms_cross_track_error_m": 0.1551,
         "stops": [{"reason": "gnss-stale", "t_s": 20.42}, {"reason": "mcs-stale", "t_s": 33.46}],
         "sim_time_s": 40.0, "raceline_lap_time_s": 81.609, "footprint_m": FOOTPRINT},
        {"/scene": 427, "/gnss/fix": 381, "/mcs/feedback": 781, "/ekf/pose": 2001, "/tf": 2001,
         "/drive/command": 2001, "/drive/timing": 401, "/sim/truth": 401, "/drive/watchdog": 5,
         "/lap": 2, "/lap/delta": 2001}),
    "reactive-faults": (
        ["--mode", "reactive", "--seed", "3", "--duration", "20", "--sim-fault", "camera-freeze@10:0.5",
         "--sim-fault", "sensor-nan@15:0.3"],
        {"ended": "duration", "laps_completed": 0, "lap_times_s": [], "sector_times_s": [], "off_track_events": 0,
         "max_outside_m": 0.0, "max_cross_track_error_m": 3.7333, "rms_cross_track_error_m": 2.178,
         "stops": [{"reason": "camera-stale", "t_s": 10.333}], "sim_time_s": 20.033, "raceline_lap_time_s": 81.609,
         "footprint_m": FOOTPRINT},
        {"/scene": 21, "/gnss/fix": 198, "/mcs/feedback": 401, "/ekf/pose": 602, "/tf": 602, "/drive/command": 602,
         "/drive/timing": 121, "/sim/truth": 121, "/perception/scan": 585, "/camera/image/compressed": 37,
         "/drive/watchdog": 3, "/lap": 1, "/lap/delta": 602}),
}


def _topic_counts(path: Path) -> dict[str, int]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    return {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_seeded_run_is_what_it_was(cli, tmp_path, case):
    args, figures, topics = CASES[case]
    log = tmp_path / "run.mcap"
    r = cli("drive", *args, "--json", "--log", log)
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert {k: s[k] for k in FIGURES} == figures
    if topics is not None:
        assert _topic_counts(log) == topics
