"""gnss.ntrip against a local caster (tests/gnss/_caster.py) serving the real RTCM captures."""

from __future__ import annotations

import contextlib
import os
import select
import time
import tty
from pathlib import Path

import pynmea2
import pytest
from _caster import TABLE, Caster
from pyrtcm import RTCMParseError, RTCMReader
from pyrtcm.rtcmtypes_core import PARSE_NONE

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.gnss import ntrip
from av4ev_cli.gnss.fix import Fix, FixQuality
from av4ev_cli.gnss.nmea import parse_bytes

PW = "s3cret-Pw"
CAPTURES = ["pygpsdata-NTRIP-USCL00CHL0.log", "pygpsdata-RTCM3.log", "pygpsdata-MIXED-RTCM3BADCRC.log",
            "pygpsdata-NTRIP-1300-1302.log"]
FIX = Fix(None, 40.4372, -86.9447, 190.0, FixQuality.RTK_FLOAT, sats=15, hdop=0.7)


def good_frames(path: Path) -> tuple[bytes, int]:
    """The frames of a capture whose CRC is good by pyrtcm's own parse (a payload it cannot decode is still
    a good frame), and their count."""
    out, n = b"", 0
    with path.open("rb") as f:
        for raw, _ in RTCMReader(f, quitonerror=0, parsed=PARSE_NONE):
            try:
                RTCMReader.parse(raw)
            except RTCMParseError:  # the CRC failed
                continue
            except Exception:  # noqa: BLE001 - decoding limits of pyrtcm (1302 in the SSR capture)
                pass
            out += raw
            n += 1
    return out, n


class PtyReceiver:
    """A pty: the client writes to its slave (as to a serial receiver), the test reads the master."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.got = bytearray()
        import serial

        self.port = serial.Serial(os.ttyname(self.slave), 115200, timeout=0, write_timeout=1.0)

    def drain(self, until_bytes: int, timeout_s: float = 5.0) -> bytes:
        end = time.monotonic() + timeout_s
        while len(self.got) < until_bytes and time.monotonic() < end:
            r, _, _ = select.select([self.master], [], [], 0.05)
            if r:
                self.got += os.read(self.master, 65536)
        time.sleep(0.1)  # anything beyond the expected bytes would show here
        while select.select([self.master], [], [], 0.05)[0]:
            self.got += os.read(self.master, 65536)
        return bytes(self.got)

    def close(self) -> None:
        self.port.close()
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def rx():
    r = PtyReceiver()
    yield r
    r.close()


def rtcm(shared_data: Path, name: str) -> Path:
    p = shared_data / "rtcm" / name
    if not p.is_file():
        pytest.skip(f"{p} not found")
    return p


def client(caster: Caster, out, mount: str = "VRS1", version: int = 2, password: str = PW, **kw) -> ntrip.NtripClient:
    url = ntrip.parse_url(f"ntrip://kart@127.0.0.1:{caster.port}/{mount}", version)
    return ntrip.NtripClient(url, password, out, position=lambda: FIX, **kw)


# --- URL, redaction, source table ---

def test_parse_url_forms():
    u = ntrip.parse_url("ntrip://me@caster.example.org:2102/VRS3")
    assert (u.host, u.port, u.mountpoint, u.user, u.tls, u.version) == ("caster.example.org", 2102, "VRS3", "me",
                                                                         False, 2)
    u = ntrip.parse_url("ntrips://caster.example.org/MP", version=1)
    assert (u.port, u.tls, u.version, u.user) == (2101, True, 1, "")
    assert u.label == "ntrips://caster.example.org:2101/MP (NTRIP 1)"


@pytest.mark.parametrize("text, where", [("http://h:2101/MP", "url"), ("ntrip://me@h:2101/", "url"),
                                         ("ntrip://me@h:99999/MP", "url"), ("ntrip://me@:2101/MP", "url")])
def test_parse_url_rejects(text, where):
    with pytest.raises(InputError) as e:
        ntrip.parse_url(text)
    assert e.value.where == where


def test_password_in_url_is_refused_and_not_repeated():
    with pytest.raises(InputError) as e:
        ntrip.parse_url(f"ntrip://me:{PW}@h:2101/MP")
    assert PW not in str(e.value) and "password" in str(e.value)


def test_bad_version():
    with pytest.raises(InputError) as e:
        ntrip.parse_url("ntrip://h/MP", version=3)
    assert e.value.where == "version"


def test_redact_plain_and_basic_auth_forms():
    import base64

    b64 = base64.b64encode(PW.encode()).decode()
    assert ntrip.redact(f"x {PW} y {b64}", PW) == "x *** y ***"
    assert ntrip.redact("nothing", "") == "nothing"
    header = base64.b64encode(f"kart:{PW}".encode()).decode()  # what the Authorization header carries
    assert ntrip.redact(f"echo {header}", PW, "kart") == "echo ***"
    assert ntrip.redact(f"rejected Authorization: Basic {header}", None) == "rejected Authorization: Basic ***"


def _one_answer_caster(answers: list[bytes]) -> tuple[int, object]:
    """A server on 127.0.0.1 that answers each connection with the next of ``answers`` and closes."""
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)

    def run() -> None:
        for a in answers:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(2.0)
                with contextlib.suppress(OSError):
                    conn.recv(4096)
                    conn.sendall(a)
        srv.close()

    threading.Thread(target=run, daemon=True).start()
    return srv.getsockname()[1], srv


def test_a_caster_echoing_the_credentials_in_its_refusal_leaks_nothing():
    import base64

    token = base64.b64encode(f"kart:{PW}".encode()).decode()
    port, _ = _one_answer_caster([b"HTTP/1.1 401 Unauthorized\r\n\r\nrejected Authorization: Basic "
                                  + token.encode() + b" and " + token.encode()])
    with pytest.raises(WorkFailed) as e:
        ntrip.NtripClient(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{port}/VRS1"), PW, _Sink(), send_gga=False).start()
    assert "401" in str(e.value) and token not in str(e.value) and PW not in str(e.value)


def test_a_status_line_that_makes_no_sense_is_one_line():
    port, _ = _one_answer_caster([b"HTTP/1.1 \xc2\xb9\xc2\xb2\xc2\xb3 OK\r\n\r\n"])  # superscript digits
    with pytest.raises((InputError, WorkFailed)) as e:
        ntrip.NtripClient(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{port}/VRS1"), PW, _Sink(), send_gga=False).start()
    assert "\n" not in str(e.value) and "ValueError" not in str(e.value)


class _Sink:
    def __init__(self) -> None:
        self.data = b""

    def write(self, b: bytes) -> int:
        self.data += b
        return len(b)


def test_shared_port_holds_frames_in_order_without_counting_them_as_failures():
    class Port:
        def __init__(self) -> None:
            self.data, self.is_open = b"", True

        def write(self, b: bytes) -> int:
            if not self.is_open:
                raise OSError("closed")
            self.data += b
            return len(b)

        def flush(self) -> None:
            if not self.is_open:
                raise OSError("closed")

    shared = ntrip.SharedPort()
    shared.write(b"A")
    shared.flush()  # nothing attached yet: no error
    first = shared.attach(Port())
    shared.write(b"B")
    first.is_open = False  # the preflight closed its port
    shared.write(b"C")
    shared.flush()
    second = shared.attach(Port())
    shared.write(b"D")
    assert first.data == b"AB" and second.data == b"CD" and shared.held_dropped == 0


def test_parse_sourcetable_and_distance():
    table = ntrip.parse_sourcetable(TABLE + "CAS;x;y\r\nSTR;short;id\r\nSTR;x\r\n")
    assert [m.name for m in table] == ["VRS1", "BASE2", "short"]
    vrs, base = table[0], table[1]
    assert vrs.nmea and not base.nmea and vrs.format == "RTCM 3.2" and vrs.nav_system == "GPS+GLO"
    assert (vrs.lat_deg, vrs.lon_deg) == (40.43, -86.92)
    d = vrs.distance_km(40.43, -86.92 + 1.0)  # one degree of longitude at 40.43 N: 84.6 km
    assert d is not None and abs(d - 84.6) < 0.5
    assert table[2].distance_km(0.0, 0.0) is None


def test_gga_field_13_is_the_receivers_differential_age():
    s = str(pynmea2.GGA("GN", "GGA", ("123519.00", "4025.8000", "N", "08655.2000", "W", "4", "12", "0.9",
                                      "200.0", "M", "-34.0", "M", "1.4", "0001")))
    fixes, _ = parse_bytes((s + "\r\n").encode())
    assert fixes[0].diff_age_s == 1.4 and fixes[0].quality == FixQuality.RTK_FIXED


# --- the stream ---

@pytest.mark.parametrize("name", CAPTURES)
@pytest.mark.parametrize("version, chunked", [(2, False), (2, True), (1, False)])
def test_receiver_gets_exactly_the_good_frames(shared_data, rx, name, version, chunked):
    path = rtcm(shared_data, name)
    data = path.read_bytes()
    want, n = good_frames(path)
    caster = Caster(data, chunked=chunked, chunk=997)
    try:
        with client(caster, rx.port, version=version, gga_interval_s=0.2) as c:
            got = rx.drain(len(want))
            snap = c.snapshot()
    finally:
        caster.stop()
    assert got == want
    assert snap["frames"] == n and sum(snap["by_type"].values()) == n
    assert snap["bytes_received"] == len(data) and snap["bytes_forwarded"] == len(want)
    assert snap["correction_age_s"] is not None and snap["correction_age_s"] < 5
    if "BADCRC" in name:
        assert snap["bad_crc_frames"] >= 1 and len(want) < len(data)
        assert snap["dropped_bytes"] > 0
    else:
        assert snap["bad_crc_frames"] == 0


def test_frames_split_across_tiny_reads(shared_data, rx):
    path = rtcm(shared_data, "pygpsdata-MIXED-RTCM3BADCRC.log")
    want, _ = good_frames(path)
    caster = Caster(path.read_bytes(), chunk=7, pause_s=0.0005, chunked=True)  # 7-byte HTTP chunks
    try:
        with client(caster, rx.port, send_gga=False):
            got = rx.drain(len(want))
    finally:
        caster.stop()
    assert got == want


@pytest.mark.parametrize("version", [1, 2])
def test_gga_reaches_the_caster_for_a_vrs_mountpoint(shared_data, rx, version):
    caster = Caster(rtcm(shared_data, "pygpsdata-RTCM3.log").read_bytes())
    try:
        with client(caster, rx.port, version=version, gga_interval_s=0.2) as c:
            time.sleep(0.65)
            sent = c.snapshot()["gga_sent"]
    finally:
        caster.stop()
    assert sent >= 3 and len(caster.gga) >= 3  # one with the request (header in NTRIP 2, body in 1), then every 0.2 s
    msg = pynmea2.parse(caster.gga[-1], check=True)
    assert abs(msg.latitude - FIX.lat_deg) < 1e-7 and abs(msg.longitude - FIX.lon_deg) < 1e-7
    assert msg.gps_qual == 5  # RTK float, as the receiver has it


def test_no_gga_for_a_single_base_mountpoint(shared_data, rx):
    caster = Caster(rtcm(shared_data, "pygpsdata-RTCM3.log").read_bytes())
    try:
        with client(caster, rx.port, mount="BASE2", gga_interval_s=0.1) as c:
            time.sleep(0.4)
            assert not c.gga_wanted and c.snapshot()["gga_sent"] == 0
    finally:
        caster.stop()
    assert caster.gga == []


def test_caster_restart_is_survived(shared_data, rx):
    path = rtcm(shared_data, "pygpsdata-NTRIP-USCL00CHL0.log")
    want, n = good_frames(path)
    caster = Caster(path.read_bytes(), hold_s=None)
    try:
        with client(caster, rx.port, backoff_s=(0.1, 0.2)) as c:
            rx.drain(len(want))
            caster.restart(down_s=0.5)
            got = rx.drain(2 * len(want), timeout_s=6.0)
            kinds = [e.kind for e in c.events()]
            snap = c.snapshot()
    finally:
        caster.stop()
    assert got == want + want
    assert "disconnected" in kinds and "reconnected" in kinds
    assert snap["connected_times"] == 2 and snap["frames"] == 2 * n and caster.streams == 2


def test_wrong_mountpoint_lists_the_source_table_v1_and_v2(shared_data, rx):
    caster = Caster(b"")
    try:
        for version in (1, 2):  # v1: the caster answers with its table; v2: 404, the table is fetched
            with pytest.raises(InputError) as e:
                client(caster, rx.port, mount="NOPE", version=version).start()
            assert e.value.where == "mountpoint" and "VRS1" in str(e.value) and "BASE2" in str(e.value)
    finally:
        caster.stop()


def test_bad_credentials_is_work_failed_with_the_answer(shared_data, rx):
    caster = Caster(b"")
    try:
        with pytest.raises(WorkFailed) as e:
            client(caster, rx.port, password="wrong-Pw").start()
    finally:
        caster.stop()
    assert "401" in str(e.value) and "bad user or password" in str(e.value) and "wrong-Pw" not in str(e.value)


def test_unreachable_caster_is_input_error(rx):
    caster = Caster(b"")
    port = caster.port
    caster.stop()
    url = ntrip.parse_url(f"ntrip://kart@127.0.0.1:{port}/VRS1")
    with pytest.raises(InputError) as e:
        ntrip.NtripClient(url, PW, rx.port, send_gga=False).start()
    assert e.value.where == "url" and PW not in str(e.value)


def test_password_never_in_labels_events_or_counters(shared_data, rx):
    path = rtcm(shared_data, "pygpsdata-RTCM3.log")
    caster = Caster(path.read_bytes(), hold_s=0.2)
    try:
        c = client(caster, rx.port, backoff_s=(0.1,))
        with c:
            time.sleep(0.6)  # at least one drop and reconnect
            events = c.events()
            text = repr(c.snapshot()) + c.label + "".join(e.message for e in events)
    finally:
        caster.stop()
    assert events and PW not in text
    assert any("Authorization: Basic" in r for r in caster.requests)  # the caster did get the credentials


@pytest.mark.parametrize("text, says", [
    ("ntrip://me@::1:2101/VRS", "IPv6 address takes brackets"),
    ("ntrip://me@127.0.0.1:2101/VR S", "is not one name"),
    ("ntrip://me@127.0.0.1:2101/VRS/extra", "is not one name"),
    ("ntrip://me@127.0.0.1:2101/VRS%0A", "is not one name"),
])
def test_urls_that_would_send_a_broken_request_are_refused(text, says):
    with pytest.raises(InputError, match=says) as e:
        ntrip.parse_url(text)
    assert e.value.where == "url"


def test_a_web_server_is_not_taken_for_a_caster():
    port, _ = _one_answer_caster([b"HTTP/1.1 200 OK\r\nContent-Type: text/html\r\n\r\n<html>hello</html>"])
    with pytest.raises(InputError, match="without an NTRIP stream"):
        ntrip.NtripClient(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{port}/VRS1"), PW, _Sink(), send_gga=False).start()


def test_a_listed_mountpoint_answered_with_the_table_says_so():
    body = TABLE.encode()
    port, _ = _one_answer_caster([b"SOURCETABLE 200 OK\r\n\r\n" + body])
    with pytest.raises(WorkFailed, match="lists 'VRS1' but answered with its source table"):
        ntrip.NtripClient(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{port}/VRS1", version=1), PW, _Sink(),
                          send_gga=False).start()
