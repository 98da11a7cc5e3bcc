"""Recorder: fix gating on generated RTK streams, thinning, loop closure, journal, track building."""

import dataclasses
import math
import os
import time

import numpy as np
import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.gnss.nmea import parse_bytes
from av4ev_cli.gnss.receiver_model import loop_stream
from av4ev_cli.gnss.recorder import Journal, Recorder, RecorderSettings, fixes_csv_text, read_journal
from av4ev_cli.track import load_track
from av4ev_cli.track_io import save_track

Q = FixQuality


def _run(data: bytes, **kw) -> Recorder:
    rec = Recorder(RecorderSettings(**kw))
    for f in parse_bytes(data)[0]:
        rec.offer(f)
        if rec.done:
            break
    rec.finish()
    return rec


def test_rtk_fixed_stream_accepted_everywhere():
    data = loop_stream(laps=0.8)
    n = len(parse_bytes(data)[0])
    for level in ("rtk-fixed", "rtk-float", "dgps", "gps"):
        rec = _run(data, min_fix=level)
        assert rec.stats.accepted == n and sum(rec.stats.rejected.values()) == 0


def test_float_stretch_rejected_only_with_rtk_fixed():
    data = loop_stream(laps=0.8, quality=lambda i: Q.RTK_FLOAT if 40 <= i < 60 else Q.RTK_FIXED)
    n = len(parse_bytes(data)[0])
    strict = _run(data, min_fix="rtk-fixed")
    assert strict.stats.rejected["below_min_fix"] == 20 and strict.stats.accepted == n - 20
    assert _run(data, min_fix="rtk-float").stats.accepted == n


def test_gps_and_no_fix_counted_by_reason():
    data = loop_stream(laps=0.8, quality=lambda i: Q.GPS if i % 10 == 0 else Q.NONE if i % 10 == 1 else Q.RTK_FIXED)
    rec = _run(data)
    n = len(parse_bytes(data)[0])
    assert rec.stats.rejected["below_min_fix"] == math.ceil(n / 10)
    assert rec.stats.rejected["no_fix"] == len(range(1, n, 10))


def test_jumps_rejected_by_top_speed():
    # 3 m/s at 5 Hz; epochs 50 and 51 are 30 m off (a multipath outlier)
    data = loop_stream(laps=0.8, offset_m=lambda i: (30.0, 0.0) if i in (50, 51) else (0.0, 0.0))
    rec = _run(data, max_speed_mps=7.5)
    assert rec.stats.rejected["jump"] == 2
    pts = np.asarray(rec.points)
    r = np.hypot(pts[:, 0] - (pts[0, 0] - 20.0), pts[:, 1] - pts[0, 1])
    assert np.all(np.abs(r - 20.0) < 0.1)  # no point off the circle


def test_persistent_jump_is_followed():
    # the receiver really moves 30 m (e.g. the first fixes were wrong): after 5 consistent fixes, follow it
    data = loop_stream(laps=0.8, offset_m=lambda i: (30.0, 0.0) if i >= 50 else (0.0, 0.0))
    rec = _run(data)
    assert rec.stats.rejected["jump"] == 4
    assert rec.stats.accepted == len(parse_bytes(data)[0]) - 4
    pts = np.asarray(rec.points)
    centre = pts[0] - (20.0, 0.0)
    off = np.minimum(np.abs(np.hypot(*(pts - centre).T) - 20.0),
                     np.abs(np.hypot(*(pts - centre - (30.0, 0.0)).T) - 20.0))
    assert np.all(off < 0.1)  # on the circle or on the moved one: nothing drawn across the jump


def test_outlier_first_fix_restarts_the_recording():
    # a receiver glitch at the start (latitude 0, thousands of km away) must not anchor the track,
    # nor be joined to the real path by millions of points
    fixes = parse_bytes(loop_stream(laps=1.3))[0]
    glitch = dataclasses.replace(fixes[0], lat_deg=0.0, time_s=fixes[0].time_s - 0.2)
    rec = Recorder(RecorderSettings(auto_close=True, min_length_m=50.0))
    for f in [glitch, *fixes]:
        rec.offer(f)
        if rec.done:
            break
    assert rec.stats.rejected["jump"] == 4 and rec.origin is not None
    assert rec.origin.lat_deg == pytest.approx(40.4377, abs=1e-4)  # the real first fix, not latitude 0
    assert rec.origin.lon_deg == pytest.approx(-86.9444, abs=1e-3)
    assert rec.closed and rec.loop_length_m == pytest.approx(2 * math.pi * 20.0, rel=0.01)
    assert len(rec.points) < 300


def test_spacing_is_arc_length():
    rec = _run(loop_stream(laps=0.9), spacing_m=0.5)
    seg = np.hypot(*np.diff(np.asarray(rec.points), axis=0).T)
    assert np.allclose(seg, 0.5, atol=0.01)


def test_period_mode():
    rec = _run(loop_stream(laps=0.9, rate_hz=10.0), spacing_m=None, period_s=1.0)
    dt_s = np.diff(rec.point_times)
    assert np.allclose(dt_s, 1.0, atol=1e-6) and len(rec.points) > 30


def test_auto_close_without_overlap():
    rec = _run(loop_stream(laps=1.5, radius_m=20.0), auto_close=True, min_length_m=50.0, spacing_m=0.5)
    assert rec.closed and rec.done
    pts = np.asarray(rec.points)
    closing = math.hypot(*(pts[-1] - pts[0]))
    assert 0.25 <= closing <= 0.75  # the last point is one spacing-ish before the first, never on or past it
    assert rec.loop_length_m == pytest.approx(2 * math.pi * 20.0, rel=0.01)
    ang = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0] - (pts[0, 0] - 20.0)))
    assert ang[-1] - ang[0] < 2 * math.pi  # less than one full turn: ends do not overlap


def test_standing_still_makes_no_points():
    data = loop_stream(speed_mps=0.05, laps=0.01, rate_hz=1.0, radius_m=5.0)
    rec = _run(data)
    assert rec.stats.accepted > 5 and len(rec.points) == 1 and "did not move" in rec.no_track_reason()


def test_journal_round_trip_and_torn_line(tmp_path):
    fixes = parse_bytes(loop_stream(laps=0.3))[0]
    j = Journal(tmp_path / "t.yaml.journal", {"settings": RecorderSettings().to_dict()})
    rec = Recorder(RecorderSettings(), j)
    for f in fixes:
        rec.offer(f)
    j.close(remove=False)
    with open(j.path, "a") as fh:
        fh.write('{"t": 12.0, "lat": 4')  # torn by kill -9
    got = read_journal(j.path)
    header, back = got.header, got.fixes
    assert got.torn_last and got.bad_lines == 0 and len(back) == len(fixes)
    assert [(f.lat_deg, f.lon_deg, f.quality) for f in back] == [(f.lat_deg, f.lon_deg, f.quality) for f in fixes]
    assert RecorderSettings.from_dict(header["settings"], "x") == RecorderSettings()
    with pytest.raises(InputError, match="earlier run"):
        Journal(j.path, {})


def test_journal_is_fsynced_within_a_second(tmp_path, monkeypatch):
    synced = []  # (fd, inode) of every fsync
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append((fd, os.fstat(fd).st_ino)) or real_fsync(fd))
    path = tmp_path / "a.journal"
    j = Journal(path, {})
    inode = path.stat().st_ino
    assert (j._fd, inode) in synced  # the header is on disk before recording starts
    synced.clear()
    rec = Recorder(RecorderSettings(), j)
    rec.offer(parse_bytes(loop_stream(laps=0.01))[0][0])
    assert not [s for s in synced if s[1] == inode]  # buffered: not every fix costs an fsync
    time.sleep(0.3)
    rec.tick()
    assert [s for s in synced if s[1] == inode], "no fsync of the journal within SYNC_S"
    # read through a separate descriptor: the bytes are in the file
    assert len(path.read_text().splitlines()) == 2
    j.close(remove=True)
    assert not path.exists()


def test_not_a_journal(tmp_path):
    p = tmp_path / "x.journal"
    p.write_text("hello\n")
    with pytest.raises(InputError, match="not an av4ev"):
        read_journal(p)


@pytest.mark.parametrize("what", ["left", "right"])
def test_boundary_gives_centre_line_inside(tmp_path, what):
    rec = _run(loop_stream(laps=1.5, radius_m=20.0), auto_close=True, what=what, half_width_m=2.0)
    t = rec.build_track("b", "test", tmp_path / "b.yaml")
    save_track(t, tmp_path / "b.yaml")
    back = load_track(tmp_path / "b.yaml")
    edge = back.left_m if what == "left" else back.right_m
    assert edge is not None and (back.right_m is None if what == "left" else back.left_m is None)
    c = edge.mean(axis=0)
    r_edge = np.hypot(*(edge - c).T).mean()
    r_centre = np.hypot(*(back.xy_m - c).T).mean()
    # counter-clockwise circle: the left edge is inside, so the centre is outside it, and vice versa
    assert r_centre - r_edge == pytest.approx(2.0 if what == "left" else -2.0, abs=0.05)
    assert np.allclose(back.w_left_m, 2.0) and back.closed


def test_raw_csv():
    fixes = parse_bytes(loop_stream(laps=0.05, sigma_m=0.02))[0]
    lines = fixes_csv_text(fixes).splitlines()
    assert lines[0].split(",")[:7] == ["time_s", "utc", "lat_deg", "lon_deg", "alt_m", "quality", "sigma_m"]
    assert len(lines) == len(fixes) + 1
    row = lines[1].split(",")
    assert row[5] == "rtk-fixed" and float(row[6]) == pytest.approx(0.02, abs=1e-3)
    assert float(row[2]) == pytest.approx(fixes[0].lat_deg, abs=1e-9)


def _lap_then(past_start_m: float, stand_s: float, r_m: float = 10.0, v_mps: float = 3.0, rate_hz: float = 10.0):
    """Fixes of one counter-clockwise lap ending on the start, ``past_start_m`` more, then standing ``stand_s``."""
    from av4ev_cli.geo import Origin
    from av4ev_cli.gnss.receiver_model import nmea_stream

    a_end = 2 * math.pi + past_start_m / r_m
    n_move = int(round(a_end * r_m / v_mps * rate_hz)) + 1
    a = np.concatenate([np.linspace(0.0, a_end, n_move), np.full(int(stand_s * rate_hz), a_end)])
    speed = np.where(np.arange(len(a)) < n_move, v_mps, 0.0)
    data = b"".join(e for _, e in nmea_stream(np.arange(len(a)) / rate_hz, r_m * np.cos(a), r_m * np.sin(a),
                                              Origin(40.0, -86.0, 180.0), speed_mps=speed,
                                              course_deg=np.degrees(-a)))
    return parse_bytes(data)[0], n_move


def _feed_until_done(rec: Recorder, fixes) -> int:
    for i, f in enumerate(fixes):
        rec.offer(f)
        if rec.done:
            return i + 1
    return len(fixes)


def test_closing_ends_when_the_distance_rises():
    fixes, n_move = _lap_then(past_start_m=1.2, stand_s=3.0)
    rec = Recorder(RecorderSettings(auto_close=True, min_length_m=40.0))
    used = _feed_until_done(rec, fixes)
    assert rec.closed and used <= n_move  # before the kart stopped
    assert math.hypot(*np.subtract(rec.points[-1], rec.points[0])) < 0.75


def test_closing_ends_after_standing_one_second_of_receiver_time():
    fixes, n_move = _lap_then(past_start_m=0.0, stand_s=3.0)
    rec = Recorder(RecorderSettings(auto_close=True, min_length_m=40.0))
    used = _feed_until_done(rec, fixes)
    assert rec.closed and used - n_move == 11  # the stop, then ten more fixes at 10 Hz: 1.0 s standing
    assert rec.stats.stationary == 11


def test_quiet_source_closes_only_while_closing():
    fixes, n_move = _lap_then(past_start_m=0.0, stand_s=0.0)
    rec = Recorder(RecorderSettings(auto_close=True, min_length_m=40.0))
    half = len(fixes) // 2
    _feed_until_done(rec, fixes[:half])
    rec.source_quiet()  # half a lap: not back at the start, nothing to close
    assert not rec.closing and not rec.closed
    _feed_until_done(rec, fixes[half:])
    assert rec.closing and not rec.closed  # back at the start, the distance still falling
    rec.source_quiet()
    assert rec.closed and rec.loop_length_m == pytest.approx(2 * math.pi * 10.0, rel=0.01)
