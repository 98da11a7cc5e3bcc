"""gpsd ATT reports -> Heading items of the gpsd source, against a local gpsd-protocol server (_gpsd_server.py)."""

from __future__ import annotations

import json
import math
import time

import pytest
from _gpsd_server import GpsdServer, att, line, tpv
from hypothesis import given
from hypothesis import strategies as st

from av4ev_cli.errors import ExitStatus
from av4ev_cli.geo import wrap_pi
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.heading import GPSD_ATT, Heading, heading_from_yaw, yaw_from_heading
from av4ev_cli.gnss.nmea import parse_bytes
from av4ev_cli.gnss.receiver_model import loop_stream
from av4ev_cli.gnss.sources import SourceEvent
from av4ev_cli.gnss.sources.gpsd import MAX_GPSD_LINE, WATCH, GpsdCounts, gpsd, heading_from_att
from av4ev_cli.track import load_track

T0 = 1717243200.0  # 2024-06-01T12:00:00Z
LAT, LON = 40.4377, -86.9444


def _collect(source, want: int, timeout_s: float = 10.0) -> list:
    """The source's items (ticks dropped) until ``want`` Fix/Heading items arrived or the time is up."""
    out: list = []
    end = time.monotonic() + timeout_s
    try:
        for item in source:
            if item is not None:
                out.append(item)
            if sum(isinstance(i, (Fix, Heading)) for i in out) >= want or time.monotonic() > end:
                break
    finally:
        source.close()
    return out


def _data(items: list) -> list:
    return [i for i in items if isinstance(i, (Fix, Heading))]


def test_att_at_10_hz_interleaved_with_5_hz_tpv():
    # a dual-antenna receiver behind gpsd: ATT every 0.1 s, a TPV every other epoch, paced in real time
    n = 16
    headings = [(350.0 + 7.3 * i) % 360.0 for i in range(n)]  # crosses north: 350 -> 357.3 -> 4.6 ...
    epochs, sent = [], []
    for i in range(n):
        t = T0 + 0.1 * i
        ep = b""
        if i % 2 == 0:
            ep += tpv(t, LAT + 1e-6 * i, LON)
            sent.append(("fix", t))
        ep += att(t, headings[i], pitch=1.5, roll=-0.4, mheading=(headings[i] + 4.0) % 360.0)
        sent.append(("att", headings[i]))
        epochs.append(ep)
    srv = GpsdServer([epochs], period_s=0.1, piece=37)  # and cut mid-line: lines span recv()s
    src = gpsd(srv.address)
    t_start = time.monotonic()
    items = _collect(src, want=len(sent))
    took = time.monotonic() - t_start
    srv.close()
    assert srv.watch_ok == [True] and srv.watch_requests[0] == WATCH
    got = []
    for it in _data(items):
        if isinstance(it, Fix):
            got.append(("fix", it.time_s))
        else:
            assert it.kind == GPSD_ATT == "gpsd ATT"
            got.append(("att", it.heading_deg))
    assert got == sent  # every report, in the order gpsd sent it
    assert [i for i in items if isinstance(i, SourceEvent)] == []
    assert src.counts == GpsdCounts(att_headings=n, att_no_heading=0, att_bad=0, bad_lines=0)
    assert took >= 0.1 * (n - 1) * 0.9  # they came paced, not all at once


def test_gpsd_that_sends_no_att_gives_no_headings_and_no_errors():
    epochs = [tpv(T0 + 0.2 * i, LAT, LON + 1e-6 * i) + line({"class": "SKY", "hdop": 0.6, "uSat": 17})
              for i in range(25)]
    srv = GpsdServer([epochs], period_s=0.005)
    src = gpsd(srv.address)
    items = _collect(src, want=25)
    srv.close()
    assert [type(i) for i in items] == [Fix] * 25
    assert [f.time_s for f in items] == pytest.approx([T0 + 0.2 * i for i in range(25)])
    assert items[-1].sats == 17 and items[-1].hdop == 0.6
    assert src.counts == GpsdCounts()


BAD_ATT = [
    b'{"class":"ATT","device":"/dev/ttyACM0","heading":NaN}\r\n',
    b'{"class":"ATT","device":"/dev/ttyACM0","heading":Infinity}\r\n',
    b'{"class":"ATT","device":"/dev/ttyACM0","heading":-Infinity}\r\n',
    att(T0, -0.001),
    att(T0, 360.0),
    att(T0, 361.5),
    att(T0, 1e300),
    att(T0, "123.4"),
    att(T0, True),
    att(T0, None),
    att(T0, [12.0]),
    att(T0, {"deg": 12.0}),
]
NO_HEADING_ATT = [
    line({"class": "ATT", "device": "/dev/ttyACM0", "pitch": 1.0, "roll": 2.0}),
    line({"class": "ATT", "device": "/dev/ttyACM0", "mheading": 45.0, "mag_st": "N"}),  # a compass: magnetic only
    line({"class": "ATT", "device": "/dev/ttyACM0", "yaw": 80.0}),
]
GARBAGE = [
    b'{"class":"ATT","device":"/dev/ttyACM0","heading":12\r\n',  # truncated report
    b'\xff\xfe\x00garbage\x81\r\n',
    b'[{"class":"ATT","heading":12.0}]\r\n',
    b'"ATT"\r\n',
    b'[' * 100000 + b'\r\n',  # deep nesting
]


def test_bad_att_reports_are_counted_and_skipped_and_good_ones_still_pass():
    good = [att(T0, 0.0), att(T0, 359.999), att(T0, 180)]
    epochs = ([att(T0, 10.0)] + BAD_ATT + NO_HEADING_ATT + GARBAGE + [tpv(T0, LAT, LON)] + good
              + [b"x" * (MAX_GPSD_LINE + 10), b"\r\n", tpv(T0 + 1, LAT, LON)])  # an overlong line, then on
    srv = GpsdServer([epochs], piece=4096)
    src = gpsd(srv.address)
    items = _collect(src, want=6)
    srv.close()
    data = _data(items)
    assert [type(i) for i in data] == [Heading, Fix, Heading, Heading, Heading, Fix]
    assert [h.heading_deg for h in data if isinstance(h, Heading)] == [10.0, 0.0, 359.999, 180.0]
    assert all(isinstance(h.heading_deg, float) for h in data if isinstance(h, Heading))
    c = src.counts
    assert (c.att_headings, c.att_bad, c.att_no_heading) == (4, len(BAD_ATT), len(NO_HEADING_ATT))
    assert c.bad_lines == len(GARBAGE) + 1  # + the overlong line


def test_headings_from_att_survive_a_gpsd_restart():
    s1 = [tpv(T0, LAT, LON) + att(T0, 90.0), att(T0 + 0.1, 91.0)]
    s2 = [att(T0 + 5.0, 92.0), tpv(T0 + 5.0, LAT, LON) + att(T0 + 5.1, 93.0)]
    srv = GpsdServer([s1, s2])
    src = gpsd(srv.address)
    items = _collect(src, want=6)
    srv.close()
    kinds = [i.kind for i in items if isinstance(i, SourceEvent)]
    assert kinds == ["disconnected", "reconnected"]
    assert [h.heading_deg for h in items if isinstance(h, Heading)] == [90.0, 91.0, 92.0, 93.0]
    assert src.counts.att_headings == 4 and srv.watch_ok == [True, True]


def test_the_watch_request_is_one_gpsd_accepts():
    # gpsd has no WATCH attribute for ATT (json:true streams it); an unknown attribute makes gpsd answer
    # ERROR and stay silent, which the source reports as a note
    assert GpsdServer._check_watch(WATCH) is None
    assert GpsdServer._check_watch(b'?WATCH={"enable":true,"json":true,"att":true}\n') == "unknown attribute att"
    assert WATCH.endswith(b"\n") and len(WATCH.strip()) <= 80  # gpsd's request line limit


def test_heading_to_kart_yaw_round_trip():
    # what the drive loop does with a gpsd heading: the same yaw_from_heading as for HDT/HRP
    for yaw in (-3.0, -1.2, 0.0, 0.7, 2.9):
        for offset in (-90.0, 0.0, 90.0):
            h = heading_from_att({"class": "ATT", "heading": heading_from_yaw(yaw, offset)})
            assert h is not None and h.kind == GPSD_ATT
            assert wrap_pi(yaw_from_heading(h.heading_deg, offset) - yaw) == pytest.approx(0.0, abs=1e-9)


@given(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=5), st.lists(st.floats(), max_size=2)))
def test_heading_from_att_never_raises_and_only_passes_finite_headings_in_range(v):
    h = heading_from_att({"class": "ATT", "heading": v})
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and 0.0 <= v < 360.0
    assert (h is not None) == ok
    if h is not None:
        assert h.heading_deg == float(v) and h.kind == GPSD_ATT
    assert heading_from_att({"class": "ATT"}) is None


# --- consumers that look only for Fix -----------------------------------------------------------
def _loop_epochs(with_att: bool) -> list[bytes]:
    out = []
    for i, f in enumerate(parse_bytes(loop_stream(laps=1.4, radius_m=15.0, speed_mps=3.0, rate_hz=5.0))[0]):
        ep = line({"class": "TPV", "device": "/dev/ttyACM0", "mode": 3, "status": 3, "time": f.utc,
                   "lat": f.lat_deg, "lon": f.lon_deg, "altHAE": f.alt_m, "speed": f.speed_mps,
                   "track": f.course_deg, "eph": 0.02})
        if with_att:  # two ATT per TPV (10 Hz), one of them without a heading now and then
            ep += att(T0 + i * 0.2, (f.course_deg or 0.0) % 360.0, pitch=0.3)
            ep += line({"class": "ATT", "device": "/dev/ttyACM0", "roll": 0.1}) if i % 7 == 0 else \
                att(T0 + i * 0.2 + 0.1, ((f.course_deg or 0.0) + 2.4) % 360.0)
        out.append(ep)
    return out


def test_record_waypoints_from_gpsd_with_att_is_the_same_as_without(cli, tmp_path):
    runs = {}
    for with_att in (False, True):
        srv = GpsdServer([_loop_epochs(with_att)], period_s=0.001)
        out = tmp_path / f"g{int(with_att)}.yaml"
        r = cli("record-waypoints", "--gpsd", srv.address, "--auto-close", "--min-length", "40", "-o", out,
                "--json", "--max-duration", "30")
        srv.close()
        assert r.code == ExitStatus.OK, r.err
        runs[with_att] = (r.json(), load_track(out))
    (s0, t0), (s1, t1) = runs[False], runs[True]
    assert s1["closed"] and s1["ended"] == "loop closed"
    for key in ("n_points", "length_m", "rejected", "reconnects"):
        assert s1[key] == s0[key], key
    assert t1.n_points == t0.n_points
    assert json.dumps(t1.xy_m.tolist()) == json.dumps(t0.xy_m.tolist())
    assert s0["gpsd"]["att_headings"] == 0 and s1["gpsd"]["att_headings"] > 0  # the JSON says what gpsd sent
    assert s1["gpsd"]["att_bad"] == s1["gpsd"]["bad_lines"] == 0


def test_preflight_gnss_listener_counts_fixes_from_gpsd_with_att():
    from av4ev_cli.links.gnss_link import GnssLink
    from av4ev_cli.preflight.observers import GnssObserver

    epochs = [tpv(T0 + 0.1 * i, LAT, LON) + att(T0 + 0.1 * i, 12.5) + b"not json\r\n" for i in range(10)]
    srv = GpsdServer([epochs], period_s=0.01, hold_s=1.0)
    gl, obs = GnssLink(gpsd=srv.address), GnssObserver()
    gl.add_listener(obs)
    gl.start()
    end = time.monotonic() + 5.0
    while len(obs.obs.fixes) < 10 and time.monotonic() < end:
        time.sleep(0.02)
    gl.close()
    srv.close()
    assert gl.stats().last_error is None and len(obs.obs.fixes) == 10


def test_drive_pose_sensors_take_their_heading_from_gpsd_att():
    """``drive --backend kart --gpsd`` without a BNO055: gpsd's ATT is the heading, and the fixes go out
    once it is known (the EKF's first fix needs the yaw for the lever arm)."""
    import math

    from av4ev_cli.drive.kart_pose import PoseConfig, PoseSensors
    from av4ev_cli.drive.samples import GnssFix, ImuSample
    from av4ev_cli.geo import Origin
    from av4ev_cli.gnss.heading import yaw_from_heading

    t0 = time.time()
    epochs = [tpv(t0 + 0.1 * i, 40.4377, -86.9444) + (att(t0 + 0.1 * i, 30.0 + i) if i >= 3 else b"")
              for i in range(12)]
    srv = GpsdServer([epochs], period_s=0.05, hold_s=5.0)
    clock0 = time.monotonic()
    ps = PoseSensors(PoseConfig(Origin(40.4377, -86.9444, 0.0), gpsd=f"127.0.0.1:{srv.port}",
                                heading_offset_deg=-90.0), lambda: time.monotonic() - clock0)
    ps.start()
    try:
        got: list = []
        end = time.monotonic() + 5.0
        while sum(isinstance(s, ImuSample) for s in got) < 9 and time.monotonic() < end:
            got += ps.take()
            time.sleep(0.02)
    finally:
        ps.close()
        srv.close()
    heads = [s for s in got if isinstance(s, ImuSample)]
    fixes = [s for s in got if isinstance(s, GnssFix)]
    assert len(heads) == 9 and ps.headings == 9
    assert [round(math.degrees(h.yaw_rad), 6) for h in heads] == [
        round(math.degrees(yaw_from_heading(30.0 + i, -90.0)), 6) for i in range(3, 12)]
    assert fixes and fixes[0].t_s >= heads[0].t_s  # no fix before the heading is known
    assert abs(fixes[0].x_m) < 0.01 and abs(fixes[0].y_m) < 0.01  # the origin itself


# --- the test gpsd against the real one --------------------------------------------------------------
# Lines gpsd 3.22 (Debian 12) sent to a JSON watcher, fed by gpsfake: TPV and ATT from an NMEA log of
# receiver_model.loop_stream with a $GNHDT after each GGA (RMC before GGA: a 2D TPV, then the 3D one
# of the same epoch), the SKY (its satellite list cut to three of 13) and GST from gpsd's own
# skytraq-dgps.log (shared/data/nmea, BSD terms).
GPSD_3_22 = b"".join(ln + b"\r\n" for ln in (
    b'{"class":"DEVICE","path":"/dev/pts/1","driver":"NMEA0183","activated":"2026-12-23T23:15:31.613Z",'
    b'"native":0,"bps":4800,"parity":"N","stopbits":1,"cycle":1.00}',
    b'{"class":"SKY","device":"/dev/pts/1","xdop":1.05,"ydop":0.88,"vdop":1.70,"tdop":1.47,"hdop":1.10,'
    b'"gdop":2.80,"pdop":2.10,"nSat":13,"uSat":8,"satellites":[{"PRN":7,"el":73.0,"az":42.0,"ss":19.0,"used":true,'
    b'"gnssid":0,"svid":7},{"PRN":30,"el":64.0,"az":305.0,"ss":15.0,"used":true,"gnssid":0,"svid":30},'
    b'{"PRN":51,"el":37.0,"az":160.0,"ss":31.0,"used":false,"gnssid":1,"svid":138}]}',
    b'{"class":"GST","device":"/dev/pts/1","time":"2035-11-22T21:31:41.000Z","rms":14.000,"major":31.600,'
    b'"minor":14.400,"orient":5.900,"lat":0.500,"lon":0.300,"alt":1.100}',
    b'{"class":"TPV","device":"/dev/pts/1","status":3,"mode":2,"time":"2024-06-01T12:00:09.600Z","ept":0.005,'
    b'"lat":40.437826926,"lon":-86.944460487,"track":249.9900,"magtrack":245.6254,"magvar":-4.4,"speed":3.000}',
    b'{"class":"ATT","device":"/dev/pts/1","heading":123.400}',
    b'{"class":"TPV","device":"/dev/pts/1","status":3,"mode":3,"time":"2024-06-01T12:00:09.600Z","ept":0.005,'
    b'"lat":40.437826926,"lon":-86.944460487,"altHAE":146.0000,"altMSL":180.0000,"alt":180.0000,'
    b'"track":249.9900,"magtrack":245.6254,"magvar":-4.4,"speed":3.000,"geoidSep":-34.000,"eph":13.300}',
))


def test_the_test_gpsd_greets_and_answers_the_watch_as_gpsd_3_22():
    import json
    import socket

    srv = GpsdServer([[tpv(T0, LAT, LON) + att(None, 45.0)]])
    try:
        with socket.create_connection(("127.0.0.1", srv.port), timeout=5) as conn:
            reader = conn.makefile("rb")
            first = json.loads(reader.readline())  # before any request, as gpsd does
            conn.sendall(WATCH)
            got = [reader.readline() for _ in range(5)]
    finally:
        srv.close()
    assert first == {"class": "VERSION", "release": "3.22", "rev": "3.22", "proto_major": 3, "proto_minor": 14}
    assert all(ln.endswith(b"\r\n") for ln in got)
    reports = [json.loads(ln) for ln in got]
    assert [r["class"] for r in reports] == ["DEVICES", "WATCH", "DEVICE", "TPV", "ATT"]
    assert reports[1] == {"class": "WATCH", "enable": True, "json": True, "nmea": False, "raw": 0, "scaled": False,
                          "timing": False, "split24": False, "pps": False}
    assert reports[2]["path"] == reports[0]["devices"][0]["path"] == reports[3]["device"]
    assert {"status", "mode", "time", "lat", "lon", "altHAE", "altMSL", "track", "speed", "eph"} <= set(reports[3])
    assert reports[4] == {"class": "ATT", "device": reports[3]["device"], "heading": 45.0}  # from HDT: no time


def test_reports_as_gpsd_3_22_sent_them_give_fixes_and_a_heading():
    from av4ev_cli.gnss.fix import FixQuality

    srv = GpsdServer([[GPSD_3_22]])
    src = gpsd(srv.address)
    items = _collect(src, want=3)
    srv.close()
    two_d, head, three_d = _data(items)
    assert isinstance(two_d, Fix) and isinstance(head, Heading) and isinstance(three_d, Fix)
    assert two_d.time_s == three_d.time_s == pytest.approx(1717243209.6)
    assert (two_d.alt_m, two_d.sigma_m) == (None, None) and two_d.speed_mps == 3.0 and two_d.course_deg == 249.99
    assert three_d.quality is FixQuality.RTK_FIXED and three_d.alt_m == 146.0 and three_d.sigma_m == 13.3
    assert (three_d.sats, three_d.hdop) == (8, 1.1)  # uSat and hdop of the SKY before
    assert head.heading_deg == 123.4 and head.kind == GPSD_ATT
    assert src.counts == GpsdCounts(att_headings=1)
