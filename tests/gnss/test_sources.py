"""Sources against real local stand-ins: a gpsd-protocol server, MCAP bags written here, a pty as the serial port."""

import itertools
import json
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _gpsd_server import GpsdServer, sky, tpv
from _pty_receiver import FakeReceiver, fds_on, wait_for

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.gnss.nmea import parse_bytes
from av4ev_cli.gnss.receiver_model import loop_stream
from av4ev_cli.gnss.sources import fix_from_tpv, parse_host_port
from av4ev_cli.track import load_track

Q = FixQuality
LOOP = dict(laps=1.4, radius_m=15.0, speed_mps=3.0, rate_hz=5.0)


# --- gpsd ----------------------------------------------------------------------
def _tpvs(status_of=lambda i: 3) -> list[bytes]:
    return [tpv(f.time_s, f.lat_deg, f.lon_deg, f.speed_mps, f.course_deg, status=status_of(i), alt_hae_m=f.alt_m)
            for i, f in enumerate(parse_bytes(loop_stream(**LOOP))[0])]


def _session(tpvs: list[bytes]) -> list[bytes]:
    """A SKY and a line of garbage first, then the TPVs in bursts of 20 (a receiver behind gpsd, sped up)."""
    return [sky(hdop=0.6, used=17) + b"not json at all\r\n"] + [b"".join(tpvs[i:i + 20])
                                                                for i in range(0, len(tpvs), 20)]


def _gpsd(sessions: list[list[bytes]]) -> GpsdServer:
    """THE test gpsd (_gpsd_server.py) serving these TPV sessions, one per connection."""
    return GpsdServer([_session(s) for s in sessions], period_s=0.005)


def test_gpsd_records_a_closed_loop(cli, tmp_path):
    srv = _gpsd([_tpvs()])
    r = cli("record-waypoints", "--gpsd", f"127.0.0.1:{srv.port}", "--auto-close", "--min-length", "40",
            "-o", tmp_path / "g.yaml", "--json", "--max-duration", "30")
    srv.close()
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert srv.watch_requests[0].startswith(b'?WATCH={"enable":true,"json":true}')
    assert s["closed"] and s["ended"] == "loop closed" and s["source"].startswith("gpsd 127.0.0.1")
    assert s["length_m"] == pytest.approx(2 * np.pi * 15.0, rel=0.02)
    t = load_track(tmp_path / "g.yaml")
    assert t.closed and t.n_points == s["n_points"]


def test_gpsd_status_3_and_4_are_rtk_fixed_and_float(cli, tmp_path):
    tpvs = _tpvs(lambda i: 4 if 30 <= i < 50 else 3)
    srv = _gpsd([tpvs])
    r = cli("record-waypoints", "--gpsd-server", f"127.0.0.1:{srv.port}", "--min-fix", "rtk-fixed", "--auto-close",
            "--min-length", "40", "-o", tmp_path / "g.yaml", "--json", "--max-duration", "30")
    srv.close()
    s = r.json()
    assert r.code == ExitStatus.OK and s["rejected"]["below_min_fix"] == 20


def test_gpsd_restart_reconnects_and_keeps_points(cli, tmp_path):
    tpvs = _tpvs()
    srv = _gpsd([tpvs[:120], tpvs[120:]])
    r = cli("record-waypoints", "--gpsd-server", f"127.0.0.1:{srv.port}", "--auto-close", "--min-length", "40",
            "-o", tmp_path / "g.yaml", "--json", "--max-duration", "30")
    srv.close()
    s = r.json()
    assert r.code == ExitStatus.OK, r.err
    assert s["reconnects"] == 1 and s["closed"] and "reconnected" in r.err and "disconnected" in r.err
    assert s["length_m"] == pytest.approx(2 * np.pi * 15.0, rel=0.02)


def test_gpsd_not_running_is_input_error(cli, tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    r = cli("record-waypoints", "--gpsd-server", f"127.0.0.1:{port}", "-o", tmp_path / "g.yaml")
    assert r.code == ExitStatus.USAGE and "cannot connect to gpsd" in r.err and not (tmp_path / "g.yaml.journal").exists()


def test_gpsd_that_closes_at_once_backs_off_longer_each_time(monkeypatch):
    # a gpsd that accepts and hangs up at once (or sends only garbage) must not be hammered every 0.5 s
    from av4ev_cli.gnss import sources

    srv = GpsdServer(itertools.repeat([b"not json\r\n"]), close_at_once=True)  # VERSION, garbage, hang up
    delays = []
    monkeypatch.setattr(sources.base, "sleep_ticks", lambda seconds: delays.append(seconds) or iter(()))
    events, fixes = [], []
    items = sources.gpsd(srv.address)
    for item in items:
        if isinstance(item, sources.SourceEvent):
            events.append(item.kind)
        elif item is not None:
            fixes.append(item)
        if len(delays) == 5:
            break
    items.close()
    srv.close()
    assert delays == [0.5, 1.0, 2.0, 4.0, 5.0] and events.count("disconnected") == 5 and fixes == []


def test_tpv_parsing():
    f = fix_from_tpv({"class": "TPV", "mode": 3, "status": 4, "lat": 1.5, "lon": 2.5, "alt": 9.0, "geoidSep": -34.0,
                      "time": "2024-06-01T12:00:00.000Z", "epx": 0.3, "epy": 0.4}, {"hdop": 0.9, "satellites": [
                          {"used": True}, {"used": False}, {"used": True}]})
    assert f.quality is Q.RTK_FLOAT and f.sigma_m == pytest.approx(0.5) and f.sats == 2 and f.hdop == 0.9
    assert f.sigma_source == "estimate" and f.sigma_is_estimate  # epx/epy: gpsd's, from the DOPs
    # an older gpsd's "alt" is above mean sea level: with its geoidSep it is above the ellipsoid
    assert f.alt_m == -25.0 and f.time_s == pytest.approx(1717243200.0)
    g = fix_from_tpv({"class": "TPV", "mode": 1, "lat": "x", "lon": None})
    assert g.quality is Q.NONE and not g.has_position


@pytest.mark.parametrize("text,want", [("localhost", ("localhost", 2947)), ("10.0.0.2:3000", ("10.0.0.2", 3000)),
                                       ("[::1]:2948", ("::1", 2948))])
def test_host_port(text, want):
    assert parse_host_port(text) == want


@pytest.mark.parametrize("text", ["", "host:", "host:99999", "host:0", "host:abc", "[::1"])
def test_host_port_bad(text):
    with pytest.raises(InputError):
        parse_host_port(text)


# --- MCAP bags -------------------------------------------------------------------------
NAVSATFIX_DEF = """std_msgs/Header header
NavSatStatus status
float64 latitude
float64 longitude
float64 altitude
float64[9] position_covariance
uint8 position_covariance_type
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/NavSatStatus
int8 status
uint16 service
"""


def _loop_fixes():
    return parse_bytes(loop_stream(**LOOP))[0]


def write_navsatfix_bag(path: Path, topics=("/gnss/fix",), status=2, var=0.0002, chunk_size=1024 * 1024):
    from mcap_ros2.writer import Writer

    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        schema = w.register_msgdef("sensor_msgs/msg/NavSatFix", NAVSATFIX_DEF)
        for i, fx in enumerate(_loop_fixes()):
            t_ns = 1_717_243_200_000_000_000 + i * 200_000_000
            for topic in topics:
                w.write_message(topic, schema, {
                    "header": {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": "gnss"},
                    "status": {"status": status, "service": 1}, "latitude": fx.lat_deg, "longitude": fx.lon_deg,
                    "altitude": fx.alt_m, "position_covariance": [var, 0, 0, 0, var, 0, 0, 0, 4 * var],
                    "position_covariance_type": 2}, log_time=t_ns, publish_time=t_ns, sequence=i)
        w.finish()


def test_bag_navsatfix(cli, tmp_path):
    bag = tmp_path / "run.mcap"
    write_navsatfix_bag(bag)
    r = cli("record-waypoints", "--bag", bag, "--min-fix", "rtk-fixed", "--auto-close", "--min-length", "40",
            "-o", tmp_path / "b.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["closed"] and s["rejected"]["below_min_fix"] == 0 and s["accepted_fixes"] > 100
    assert s["length_m"] == pytest.approx(2 * np.pi * 15.0, rel=0.02)
    assert s["duration_s"] == pytest.approx((s["accepted_fixes"] - 1) * 0.2, abs=0.01)
    csv_rows = (tmp_path / "b.fixes.csv").read_text().splitlines()
    assert len(csv_rows) == s["accepted_fixes"] + 1 and ",rtk-fixed,0.02" in csv_rows[1]


def test_bag_float_rejected_with_rtk_fixed(cli, tmp_path):
    bag = tmp_path / "f.mcap"
    write_navsatfix_bag(bag, var=0.02)  # GBAS with 20 cm sigma: RTK float
    r = cli("record-waypoints", "--bag", bag, "--min-fix", "rtk-fixed", "-o", tmp_path / "b.yaml", "--json")
    s = r.json()
    assert r.code == ExitStatus.FAILED and s["accepted_fixes"] == 0 and s["rejected"]["below_min_fix"] == len(_loop_fixes())


def test_bag_several_topics_needs_topic(cli, tmp_path):
    bag = tmp_path / "two.mcap"
    write_navsatfix_bag(bag, topics=("/a/fix", "/b/fix"))
    r = cli("record-waypoints", "--bag", bag, "-o", tmp_path / "b.yaml")
    assert r.code == ExitStatus.USAGE and "--topic" in r.err and "/a/fix" in r.err
    r = cli("record-waypoints", "--bag", bag, "--topic", "/b/fix", "-o", tmp_path / "b.yaml", "--json")
    assert r.code == ExitStatus.OK and r.json()["source"].endswith("topic /b/fix")
    r = cli("record-waypoints", "--bag", bag, "--topic", "/c", "-o", tmp_path / "c.yaml")
    assert r.code == ExitStatus.USAGE and "no NavSatFix" in r.err


def test_bag_foxglove_locationfix_json(cli, tmp_path):
    from mcap.writer import Writer

    bag = tmp_path / "fox.mcap"
    with bag.open("wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("foxglove.LocationFix", "jsonschema", b'{"type":"object"}')
        cid = w.register_channel("/drive/location", "json", sid)
        for i, fx in enumerate(_loop_fixes()):
            t_ns = 1_717_243_200_000_000_000 + i * 200_000_000
            msg = {"timestamp": {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}, "frame_id": "gnss",
                   "latitude": fx.lat_deg, "longitude": fx.lon_deg, "altitude": fx.alt_m,
                   "position_covariance": [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 4e-4], "position_covariance_type": 2}
            w.add_message(cid, log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns)
        w.finish()
    r = cli("record-waypoints", "--bag", bag, "--auto-close", "--min-length", "40", "-o", tmp_path / "x.yaml",
            "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["closed"] and r.json()["accepted_fixes"] > 100


def test_bag_cut_short_is_read_up_to_the_cut(cli, tmp_path):
    # a recorder killed mid-run leaves no summary or footer, and a half-written last chunk
    whole = tmp_path / "whole.mcap"
    write_navsatfix_bag(whole, chunk_size=2048)
    data = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * 0.7)])
    r = cli("record-waypoints", "--bag", cut, "-o", tmp_path / "c.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    n = len(_loop_fixes())
    assert 0.5 * n < s["accepted_fixes"] < 0.9 * n and "no index" in r.err and "damage" in r.err
    assert s["duration_s"] == pytest.approx((s["accepted_fixes"] - 1) * 0.2, abs=0.01)  # in order, no gaps
    cut.write_bytes(data[:len(data) // 100])  # cut inside the first chunk: nothing to read
    r = cli("record-waypoints", "--bag", cut, "-o", tmp_path / "d.yaml")
    assert r.code == ExitStatus.USAGE and "not a readable MCAP file (damaged before its first message" in r.err


@pytest.mark.parametrize("content", [b"", b"\x89MCAP0\r\n" + b"\x00" * 50, b"not a bag at all"])
def test_bad_bag_is_input_error(cli, tmp_path, content):
    bag = tmp_path / "bad.mcap"
    bag.write_bytes(content)
    r = cli("record-waypoints", "--bag", bag, "-o", tmp_path / "x.yaml")
    assert r.code == ExitStatus.USAGE and "--bag" in r.err


# --- serial port (a pty) ----------------------------------------------------------------------
def _feeder(rcv: FakeReceiver, data: bytes, unplug_at: int | None):
    name = os.ttyname(rcv.slave)
    wait_for(lambda: fds_on(name) >= 2)  # the command has opened the port...
    time.sleep(0.1)  # ...and flushed its input (pyserial does on open)
    if unplug_at is None:
        rcv.write(data)
        return
    rcv.write(data[:unplug_at])
    time.sleep(0.1)
    rcv.unplug()
    wait_for(lambda: fds_on(name) == 0)  # the command saw the loss and closed the port
    rcv.replug()
    name = os.ttyname(rcv.slave)
    wait_for(lambda: fds_on(name) >= 2)  # reopened after the first backoff
    time.sleep(0.1)
    rcv.write(data[unplug_at:])


@pytest.mark.parametrize("unplug", [False, True])
def test_serial_pty(cli, tmp_path, unplug):
    link = tmp_path / "gnss0"
    rcv = FakeReceiver(link)
    data = loop_stream(**LOOP)
    cut = data.index(b"$GNRMC", len(data) // 2) if unplug else None
    th = threading.Thread(target=_feeder, args=(rcv, data, cut), daemon=True)
    th.start()
    try:
        r = cli("record-waypoints", "--port", link, "--baud", "115200", "--auto-close", "--min-length", "40",
                "-o", tmp_path / "s.yaml", "--json", "--max-duration", "30")
    finally:
        th.join(10)
        rcv.close()
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["closed"] and s["length_m"] == pytest.approx(2 * np.pi * 15.0, rel=0.02)
    assert s["stream"]["bad_checksum"] == 0
    if unplug:
        assert s["reconnects"] == 1 and "lost" in r.err and "back after" in r.err
    assert load_track(tmp_path / "s.yaml").closed


def test_serial_missing_device(cli, tmp_path):
    r = cli("record-waypoints", "--port", tmp_path / "nope", "-o", tmp_path / "s.yaml")
    assert r.code == ExitStatus.USAGE and "cannot open the serial port" in r.err
