"""``--auto-close`` over a serial port (a pty): the lap ends when the distance to the start stops falling.

Three endings once the kart is back within the close radius: it drives on past the start, it stands
at the line (the receiver keeps sending), or the receiver goes quiet. Each must end the command with
exit 0 and a closed track, not wait for Ctrl-C.
"""

import math
import threading

import numpy as np
import pytest
from _pty_receiver import FakeReceiver, feed_when_open

from av4ev_cli.errors import ExitStatus
from av4ev_cli.geo import Origin
from av4ev_cli.gnss.receiver_model import nmea_stream
from av4ev_cli.track import load_track

RADIUS_M, SPEED_MPS, RATE_HZ = 10.0, 3.0, 10.0
N_LAP = int(round(2 * math.pi * RADIUS_M / SPEED_MPS * RATE_HZ))  # epochs of one lap; one more ends on the start


def drive(past_start_m: float = 0.0, stand_s: float = 0.0) -> bytes:
    """One counter-clockwise lap at 10 Hz that ends on the start point, then ``past_start_m`` further,
    then ``stand_s`` seconds standing still (speed 0, same position) while the receiver keeps sending."""
    a_end = 2 * math.pi + past_start_m / RADIUS_M
    n_move = int(round(a_end * RADIUS_M / SPEED_MPS * RATE_HZ)) + 1
    a = np.concatenate([np.linspace(0.0, a_end, n_move), np.full(int(stand_s * RATE_HZ), a_end)])
    speed = np.where(np.arange(len(a)) < n_move, SPEED_MPS, 0.0)
    return b"".join(e for _, e in nmea_stream(np.arange(len(a)) / RATE_HZ, RADIUS_M * np.cos(a),
                                              RADIUS_M * np.sin(a), Origin(40.4377, -86.9444, 180.0),
                                              speed_mps=speed, course_deg=np.degrees(-a)))


def record(cli, tmp_path, data: bytes):
    rcv = FakeReceiver(tmp_path / "gnss0")
    th = threading.Thread(target=feed_when_open, args=(rcv, data), daemon=True)
    th.start()
    try:  # the port stays open after the data: a receiver that went quiet, not one unplugged
        r = cli("record-waypoints", "--port", tmp_path / "gnss0", "--min-fix", "rtk-fixed", "--auto-close",
                "--min-length", "40", "-o", tmp_path / "lap.yaml", "--json", "--max-duration", "20")
    finally:
        th.join(10)
        rcv.close()
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["ended"] == "loop closed" and s["closed"], s["ended"]
    t = load_track(tmp_path / "lap.yaml")
    assert t.closed and t.length_m == pytest.approx(2 * math.pi * RADIUS_M, rel=0.01)
    assert 0.2 < t.segment_lengths_m[-1] < 0.8  # the ends do not overlap
    return s


def test_kart_drives_on_past_the_start(cli, tmp_path):
    # 1.2 m past the line (two points), then it stands for 5 s: the lap ended when the distance rose
    s = record(cli, tmp_path, drive(past_start_m=1.2, stand_s=5.0))
    assert s["accepted_fixes"] <= N_LAP + 1 + 4 and s["stationary_fixes"] == 0  # before it stopped


def test_kart_stands_at_the_line(cli, tmp_path):
    # back on the start point, then 5 s standing while the receiver keeps sending at 10 Hz
    s = record(cli, tmp_path, drive(stand_s=5.0))
    assert N_LAP + 1 + 5 <= s["accepted_fixes"] <= N_LAP + 1 + 15  # about one second of standing
    assert 5 <= s["stationary_fixes"] <= 15


def test_receiver_goes_quiet_at_the_line(cli, tmp_path):
    s = record(cli, tmp_path, drive())
    assert s["accepted_fixes"] == N_LAP + 1 and s["wall_time_s"] < 10
