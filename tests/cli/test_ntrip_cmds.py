"""``record-waypoints --ntrip`` and ``av4ev ntrip sourcetable`` against a local caster and a pty receiver."""

from __future__ import annotations

import datetime as dt
import itertools
import os
import select
import sys
import threading
import time
import tty
from pathlib import Path

import pynmea2
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
import contextlib

from _caster import Caster  # noqa: E402
from _gpsd_server import GpsdServer, tpv  # noqa: E402
from pyrtcm import RTCMParseError, RTCMReader  # noqa: E402
from pyrtcm.rtcmtypes_core import PARSE_NONE  # noqa: E402

from av4ev_cli.errors import ExitStatus

PW = "s3cret-Pw"


def good_frames(path: Path) -> bytes:
    """The frames pyrtcm's own parse finds a good CRC in."""
    out = b""
    with path.open("rb") as f:
        for raw, _ in RTCMReader(f, quitonerror=0, parsed=PARSE_NONE):
            try:
                RTCMReader.parse(raw)
            except RTCMParseError:
                continue
            except Exception:  # noqa: BLE001 - payloads pyrtcm cannot decode are still good frames
                pass
            out += raw
    return out


class Receiver:
    """A pty receiver: sends GGA (with differential age 1.3 s) + RMC at 10 Hz, keeps what it is sent."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.name = os.ttyname(self.slave)
        self.got = bytearray()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        t0 = dt.datetime(2026, 5, 1, 14, 0, 0)
        i = 0
        while not self._stop.is_set():
            t = t0 + dt.timedelta(seconds=0.1 * i)
            lat_min = 26.2 + i * 0.00003  # about 5.5 cm north per epoch: 0.55 m/s
            hms = t.strftime("%H%M%S.") + f"{t.microsecond // 10000:02d}"
            gga = pynmea2.GGA("GN", "GGA", (hms, f"40{lat_min:.6f}", "N", "08656.6800", "W", "4", "16", "0.6",
                                            "190.0", "M", "-34.0", "M", "1.3", "0042"))
            rmc = pynmea2.RMC("GN", "RMC", (hms, "A", f"40{lat_min:.6f}", "N", "08656.6800", "W", "1.07", "0.0",
                                            t.strftime("%d%m%y"), "", "", "R"))
            try:
                os.write(self.master, f"{rmc}\r\n{gga}\r\n".encode())
                r, _, _ = select.select([self.master], [], [], 0.1)
                if r:
                    self.got += os.read(self.master, 65536)
            except OSError:
                return
            i += 1

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def receiver():
    r = Receiver()
    yield r
    r.close()


@pytest.fixture
def capture(shared_data) -> Path:
    p = shared_data / "rtcm" / "pygpsdata-MIXED-RTCM3BADCRC.log"
    if not p.is_file():
        pytest.skip(f"{p} not found")
    return p


@pytest.fixture
def password(monkeypatch):
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", PW)
    return PW


def no_password_in(tmp_path: Path, *texts: str) -> None:
    for t in texts:
        assert PW not in t
    for f in tmp_path.rglob("*"):
        if f.is_file():
            assert PW.encode() not in f.read_bytes(), f


def test_record_with_ntrip_forwards_good_frames_and_reports(cli, tmp_path, receiver, capture, password):
    caster = Caster(capture.read_bytes())
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1",
                "--gga-interval", "0.4", "--max-duration", "1.5", "--min-speed", "0", "--spacing", "0.2", "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    n = j["ntrip"]
    want = good_frames(capture)
    assert bytes(receiver.got) == want  # the receiver's port got the good frames whole, the bad CRC dropped
    assert n["frames"] == 6 and n["bad_crc_frames"] == 1 and n["bytes_forwarded"] == len(want)
    assert n["by_type"] == {"1077": 1, "1087": 1, "1097": 1, "1127": 1, "1230": 1, "4072": 1}
    assert n["bytes_received"] == capture.stat().st_size and n["bytes_per_s"] > 0
    assert n["correction_age_s"] is not None and n["receiver_diff_age_s"] == 1.3
    assert n["gga_sent"] >= 2 and caster.gga and "4026.2" in caster.gga[-1]  # the kart's own position
    assert "corrections from ntrip://kart@127.0.0.1" in j["source"]
    assert j["accepted_fixes"] > 5 and j["output"] == str(tmp_path / "t.yaml")
    no_password_in(tmp_path, r.out, r.err)


def test_wrong_mountpoint_exits_2_with_the_table(cli, tmp_path, receiver, password):
    caster = Caster(b"")
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/NOPE",
                "-o", tmp_path / "t.yaml")
    finally:
        caster.stop()
    assert r.code == ExitStatus.USAGE and "NOPE" in r.err and "VRS1, BASE2" in r.err and "Traceback" not in r.err
    assert not (tmp_path / "t.yaml.journal").exists()
    no_password_in(tmp_path, r.out, r.err)


def test_bad_credentials_exit_1_with_the_casters_answer(cli, tmp_path, receiver, monkeypatch):
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", "not-" + PW)
    caster = Caster(b"")
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1",
                "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
    assert r.code == ExitStatus.FAILED and "401 Unauthorized" in r.err and "bad user or password" in r.err
    assert "not-" + PW not in r.err + r.out


@pytest.mark.parametrize("extra, says", [
    (["--gpsd"], "--rtcm-port"),
    (["--nmea-file", "x.nmea"], "--ntrip needs a live receiver"),
    (["--sim"], "--ntrip needs a live receiver"),
])
def test_ntrip_usage_errors(cli, tmp_path, password, extra, says):
    (tmp_path / "x.nmea").write_text("")
    extra = [str(tmp_path / e) if e.endswith(".nmea") else e for e in extra]
    r = cli("record-waypoints", *extra, "--ntrip", "ntrip://kart@127.0.0.1:2101/VRS1", "-o", tmp_path / "t.yaml")
    assert r.code == ExitStatus.USAGE and says in r.err


def test_password_in_url_refused_without_echo(cli, tmp_path, receiver, password):
    r = cli("record-waypoints", "--port", receiver.name, "--ntrip", "ntrip://kart:hunter22@127.0.0.1:2101/VRS1",
            "-o", tmp_path / "t.yaml")
    assert r.code == ExitStatus.USAGE and "--ntrip" in r.err and "hunter22" not in r.err


def test_no_password_and_no_terminal_is_exit_2(cli, tmp_path, receiver, monkeypatch):
    monkeypatch.delenv("AV4EV_NTRIP_PASSWORD", raising=False)
    r = cli("record-waypoints", "--port", receiver.name, "--ntrip", "ntrip://kart@127.0.0.1:2101/VRS1", "-o", tmp_path / "t.yaml")
    assert r.code == ExitStatus.USAGE and "AV4EV_NTRIP_PASSWORD" in r.err


def test_sourcetable_json_sorted_by_distance(cli):
    caster = Caster(b"")
    try:
        r = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--origin", "41.0,-87.4", "--json")
        plain = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--ntrip-version", "1")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    rows = r.json()["mountpoints"]
    assert [m["mountpoint"] for m in rows] == ["BASE2", "VRS1"]  # BASE2 is 8.4 km away, VRS1 about 71 km
    assert 8.0 < rows[0]["distance_km"] < 9.0 and rows[1]["vrs"] is True and rows[0]["vrs"] is False
    assert plain.code == ExitStatus.OK and "VRS1" in plain.out and "BASE2" in plain.out


def test_sourcetable_unreachable_is_exit_2(cli):
    caster = Caster(b"")
    port = caster.port
    caster.stop()
    time.sleep(0.05)
    r = cli("ntrip", "sourcetable", f"127.0.0.1:{port}")
    assert r.code == ExitStatus.USAGE and "cannot connect" in r.err and "Traceback" not in r.err


def _gpsd() -> GpsdServer:
    """THE test gpsd (tests/gnss/_gpsd_server.py): one client, a TPV (RTK fixed, dgpsAge 0.8 s) every 0.1 s
    until closed."""
    start = dt.datetime(2026, 5, 1, 14, 0, tzinfo=dt.UTC).timestamp()
    epochs = (tpv(start + i / 10, 40.4372 + i * 5e-6, -86.9447, speed=0.55, track=0.0, alt_hae_m=190.0, dgpsAge=0.8)
              for i in itertools.count())
    return GpsdServer([epochs], period_s=0.1)


def test_gpsd_with_rtcm_port(cli, tmp_path, capture, password):
    srv = _gpsd()
    rtcm_rx = Receiver()  # only its pty is used: the corrections' port
    rtcm_rx._stop.set()
    rtcm_rx._t.join(2)
    caster = Caster(capture.read_bytes())
    got = bytearray()
    try:
        r = cli("record-waypoints", "--gpsd", srv.address, "--rtcm-port", rtcm_rx.name,
                "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1", "--gga-interval", "0.3",
                "--max-duration", "1.5", "--min-speed", "0", "-o", tmp_path / "g.yaml", "--json")
        while select.select([rtcm_rx.master], [], [], 0.05)[0]:
            got += os.read(rtcm_rx.master, 65536)
    finally:
        caster.stop()
        srv.close()
        rtcm_rx.close()
    assert r.code == ExitStatus.OK, r.err
    n = r.json()["ntrip"]
    assert bytes(got) == good_frames(capture)
    assert n["receiver_diff_age_s"] == 0.8 and n["gga_sent"] >= 2
    gga = pynmea2.parse(caster.gga[-1], check=True)
    assert abs(gga.latitude - 40.4372) < 1e-3 and gga.gps_qual == 4  # built from gpsd's TPV
    no_password_in(tmp_path, r.out, r.err)


def test_caster_drop_is_an_ntrip_event_and_recording_goes_on(cli, tmp_path, receiver, capture, password):
    caster = Caster(capture.read_bytes(), hold_s=0.3)  # closes each stream after 0.3 s
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1",
                "--max-duration", "1.4", "--min-speed", "0", "--spacing", "0.2", "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["ntrip"]["connected_times"] >= 2 and j["reconnects"] == 0  # the receiver itself never dropped
    assert "ntrip:" in r.err and "lost" in r.err and "back after" in r.err
    want = good_frames(capture)
    k = j["ntrip"]["connected_times"]
    got = bytes(receiver.got)  # every stream's good frames, whole (the last may be cut by the end of the run)
    assert got.startswith(want * (k - 1)) and (want * k).startswith(got)
    assert j["ntrip"]["bytes_forwarded"] == len(got)
    no_password_in(tmp_path, r.out, r.err)


def test_live_view_rows(capture):
    import io

    from av4ev_cli.gnss import ntrip
    from av4ev_cli.gnss.corrections import Corrections, CorrectionsConfig
    from av4ev_cli.gnss.fix import Fix, FixQuality

    fix = Fix(None, 40.4372, -86.9447, 190.0, FixQuality.RTK_FIXED, diff_age_s=1.3)
    caster = Caster(capture.read_bytes())
    out = io.BytesIO()
    try:
        corr = Corrections(CorrectionsConfig(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{caster.port}/BASE2"), PW))
        corr.attach_receiver_port(out)
        corr.on_fix(fix)
        with corr:
            assert corr.wait_first_frame(3.0)
            end = time.monotonic() + 3
            while corr.report()["frames"] < 6 and time.monotonic() < end:
                time.sleep(0.02)
            rows = dict(corr.rows())
    finally:
        caster.stop()
    assert rows["corrections"].endswith("B/s, 6 frames, 1 bad CRC")
    assert rows["RTCM types"] == "1077×1 1087×1 1097×1 1127×1 1230×1 4072×1"
    assert rows["receiver diff age"] == "1.3 s" and rows["correction age"].endswith(" s")
    assert rows["GGA sent"] == "0"  # BASE2 is a single base: no GGA
    assert len(out.getvalue()) == corr.report()["bytes_forwarded"] > 0


# --- a caster that echoes the credentials, or names its mountpoints with terminal codes (issue 22, 11-12) ---

ECHO = f"user kart, password {PW}, Authorization: {{auth}}"


def _echoing_caster(status: str = "500 Internal Server Error", **kw) -> Caster:
    text = f"HTTP/1.1 {status} {ECHO}\r\nContent-Type: text/plain\r\n\r\nerror page: {ECHO}\r\n"
    return Caster(b"", answer=text.encode(), **kw)


def _leaks(*texts: str) -> list[str]:
    import base64

    token = base64.b64encode(f"kart:{PW}".encode()).decode()
    return [s for s in (PW, token) for t in texts if s in t]


def test_sourcetable_500_with_the_credentials_echoed_is_one_clean_line(cli, password):
    caster = _echoing_caster()
    try:
        r = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--user", "kart")
    finally:
        caster.stop()
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1, r.err
    assert "sent no source table: 'HTTP/1.1 500 Internal Server Error user kart, password ***, Authorization: " \
           "Basic ***'" in r.err
    assert _leaks(r.out, r.err) == []


def test_record_with_a_caster_answering_500_with_the_credentials(cli, tmp_path, receiver, password):
    caster = _echoing_caster()
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1",
                "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
    assert r.code == ExitStatus.FAILED and "answered 'HTTP/1.1 500" in r.err and "password ***" in r.err, r.err
    assert _leaks(r.out, r.err) == []
    no_password_in(tmp_path, r.out, r.err)


def test_preflight_with_a_caster_answering_503_with_the_credentials(cli, kart, password):
    from conftest import kart_config

    emu = kart(**kart_config(pose=True))
    caster = _echoing_caster("503 Service Unavailable")
    try:
        r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--duration", "0.5",
                "--kill-switch-tested", "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1")
    finally:
        caster.stop()
    assert r.code == ExitStatus.FAILED and "answered 'HTTP/1.1 503" in r.err, r.err
    assert _leaks(r.out, r.err) == []


def test_record_prints_the_casters_later_answers_scrubbed(cli, tmp_path, receiver, capture, password):
    """Served once, then every reconnect is refused with the credentials echoed: the ntrip events say so, scrubbed."""
    text = f"HTTP/1.1 503 [bold]busy\x1b[31m {ECHO}\r\n\r\n".encode()
    caster = Caster(capture.read_bytes(), hold_s=0.2, answer=text, answer_after=1)
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1",
                "--max-duration", "2.5", "--min-speed", "0", "--spacing", "0.2", "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    assert "ntrip: NTRIP caster answered 'HTTP/1.1 503 [bold]busy\\x1b[31m user kart, password ***" in r.err, r.err
    assert "\x1b" not in r.err and _leaks(r.out, r.err) == []
    no_password_in(tmp_path, r.out, r.err)


NASTY = "\x1b[31mRED[bold]B"  # an ESC sequence and rich markup in one mountpoint name


def test_sourcetable_prints_mountpoint_names_literally(cli):
    table = table_with(NASTY)
    caster = Caster(b"", table=table)
    try:
        r = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}")
        j = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--json").json()
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    assert "\\x1b[31mRED[bold]B" in r.out and "\x1b" not in r.out and "Purdue\\x07" in r.out
    assert j["mountpoints"][2]["mountpoint"] == NASTY  # JSON carries the name as it is (escaped by JSON itself)


def test_wrong_mountpoint_lists_the_names_literally(cli, tmp_path, receiver, password):
    caster = Caster(b"", table=table_with(NASTY))
    try:
        r = cli("record-waypoints", "--port", receiver.name, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/NOPE",
                "-o", tmp_path / "t.yaml")
    finally:
        caster.stop()
    assert r.code == ExitStatus.USAGE and "VRS1, BASE2, \\x1b[31mRED[bold]B" in r.err and "\x1b" not in r.err, r.err


def table_with(name: str) -> str:
    """The test caster's table with a BEL in an identifier and one more mountpoint named ``name``."""
    from _caster import TABLE

    return TABLE.replace("Purdue VRS", "Purdue\x07") + f"STR;{name};ident;RTCM 3.3;1005(1);2;GPS;;USA;40.5;-86.9;0;\r\n"
