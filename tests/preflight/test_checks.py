"""The preflight's grading, without a kart: each check's limits, the race line against the track, /sys battery."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.preflight import checks as C
from av4ev_cli.preflight.run import _battery, raceline_check
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


def test_mcs_rate_and_corruption_limits():
    assert C.mcs_info_rate(100, 5.0).status == "PASS"
    assert C.mcs_info_rate(40, 5.0).status == "FAIL"  # 8 Hz
    assert C.mcs_info_rate(0, 5.0).hint.startswith("no info report")
    # 100 frames of 35 bytes received whole, plus garbage
    assert C.mcs_corrupt(3500, 100, 35).status == "PASS"
    assert C.mcs_corrupt(3500, 70, 35).status == "WARN"  # 30 % lost: the kart's usual 1 in 5 is still PASS
    assert C.mcs_corrupt(3500, 80, 35).status == "PASS"
    assert C.mcs_corrupt(3500, 40, 35).status == "FAIL"
    assert C.mcs_corrupt(0, 0, 35).status == "FAIL"


def test_mcs_standing_and_echo():
    assert C.mcs_standing([0.0, 0.05]).status == "PASS"
    assert C.mcs_standing([0.0, 0.4]).status == "FAIL"
    assert C.mcs_neutral_echo([(0.0, 0.0)] * 5).status == "PASS"
    bad = C.mcs_neutral_echo([(0.0, 0.0), (0.2, 1.0)])
    assert bad.status == "FAIL" and "another program" in bad.hint
    assert "autonomous mode" in C.mcs_neutral_echo([]).hint


def test_can_hints_name_the_node_or_the_wiring():
    from av4ev_cli.links.can_stats import SenderProblem

    one = C.can_senders([SenderProblem("EBS", 0x102, "EBS: 0x102 EBS_Feedback silent (expected 5 Hz)")], 5)
    assert one.status == "FAIL" and "ECU is off" in one.hint and "0x102 EBS_Feedback silent" in one.hint
    mcs = C.can_senders([SenderProblem("MCS", 0x100, "MCS: 0x100 MCS_Command silent (expected 20 Hz)")], 5)
    assert "the MCS is off" in mcs.hint
    # the MCS is told by its ID, not by text that happens to hold "0x100"
    other = C.can_senders([SenderProblem("SBWS", 0x103, "SBWS: 0x103 x at 0.0x100 Hz")], 5)
    assert "the MCS is off" not in other.hint
    everything = C.can_senders([SenderProblem("n", i, f"x{i}") for i in range(5)], 5)
    assert "termination" in everything.hint
    assert C.can_error_frames({"ack": 3}, True).status == "WARN"
    assert C.can_error_frames({"bus_off": 1}, True).status == "FAIL"
    assert C.can_bus_load(85.0).status == "FAIL" and C.can_bus_load(6.0).status == "PASS"


def test_gnss_limits():
    q = [FixQuality.RTK_FIXED] * 9 + [FixQuality.RTK_FLOAT]
    assert C.gnss_fix(q, FixQuality.RTK_FIXED, True).status == "FAIL"  # the worst fix counts
    assert C.gnss_fix(q, FixQuality.RTK_FIXED, False).status == "WARN"  # not required in reactive
    assert C.gnss_fix(q, FixQuality.RTK_FLOAT, True).status == "PASS"
    assert C.gnss_diff_age([1.0, 2.0]).status == "PASS"
    assert C.gnss_diff_age([1.0, 12.0]).status == "FAIL"
    assert C.gnss_diff_age([]).status == "SKIP"
    assert C.gnss_sats([18, 9]).status == "WARN" and C.gnss_sats([5]).status == "FAIL"
    assert C.gnss_hdop([0.6, 3.5]).status == "FAIL"
    t = list(np.arange(0, 5, 0.1))
    assert C.gnss_rate(t, 5.0, True).status == "PASS"
    gap = t[:20] + t[30:]  # a 1 s hole: the drive's watchdog would stop
    assert C.gnss_rate(gap, 5.0, True).status == "FAIL"
    assert C.gnss_on_track(-1.0, 1.0, True).status == "PASS"
    assert C.gnss_on_track(0.5, 1.0, True).status == "WARN"
    far = C.gnss_on_track(5000.0, 1.0, True)
    assert far.status == "FAIL" and "km" in far.hint
    assert C.gnss_heading(None, False, True).status == "FAIL"
    assert C.gnss_heading(None, True, True).status == "WARN"  # IMU only: roll straight to align
    assert C.gnss_heading(10.0, False, True).status == "PASS"
    assert C.laptop_clock(3.0).status == "WARN"


def test_imu_calibration_and_yaw_rate():
    assert C.imu_calibration((3, 3, 0, 0)).status == "PASS"
    assert C.imu_calibration((1, 3, 3, 3)).status == "WARN"
    assert C.imu_calibration((3, 0, 3, 3)).status == "FAIL"
    assert C.imu_calibration(None).status == "FAIL"
    assert C.imu_yaw_rate([0.001] * 10).status == "PASS"
    assert C.imu_yaw_rate([0.1] * 10).status == "FAIL"


def test_laptop_disk_and_battery(tmp_path):
    assert C.disk(int(10e9), 150e3).status == "PASS"  # 1100 min at 150 kB/s
    assert C.disk(int(100e6), 150e3).status == "FAIL"  # 11 min
    bat = tmp_path / "BAT0"
    bat.mkdir()
    (bat / "type").write_text("Battery\n")
    (bat / "capacity").write_text("8\n")
    (bat / "status").write_text("Discharging\n")
    cap, dis = _battery(tmp_path)
    assert (cap, dis) == (8.0, True) and C.battery(cap, dis).status == "FAIL"
    assert C.battery(8.0, False).status == "PASS"  # charging
    assert _battery(tmp_path / "none") == (None, False)


def test_raceline_check_against_the_track():
    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    centre = RaceLine(track.xy_m.copy(), np.full(track.n_points, 3.0), True)
    assert raceline_check(track, centre, veh).status == "PASS"
    shifted = RaceLine(track.xy_m + np.array([200.0, 0.0]), centre.v_mps, True)  # another track's line
    assert raceline_check(track, shifted, veh).status == "FAIL"
    half = track.n_points // 2
    open_line = RaceLine(track.xy_m[:half].copy(), centre.v_mps[:half], False)
    assert "close" in raceline_check(track, open_line, veh).hint
    assert raceline_check(track, None, veh).status == "SKIP"
