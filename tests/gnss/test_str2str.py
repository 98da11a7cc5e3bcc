"""av4ev against a caster written by others: RTKLIB's ``str2str`` as an NTRIP caster (issue 22, item 8).

``str2str`` (Debian's ``rtklib`` package) serves a real caster's epoch (``pygpsdata-NTRIP-USCL00CHL0.log``: 35
frames of 35 types, MSM4/MSM7 for five systems, the station, the antenna, the ephemerides) on a mountpoint,
fed on its standard input one whole frame at a time, an epoch every half second, as a base station's
stream arrives. ``record-waypoints --ntrip`` and ``preflight --ntrip`` forward its corrections to the emulated
receiver (``gnss_fix="rtcm"``: RTK fixed while corrections arrive) and ``ntrip sourcetable`` lists it.

The capture is fed through stdin rather than ``-in file://...::T``: str2str reads a file at once when it starts
(before any client connects) unless a ``.tag`` file, RTKLIB's binary time tags, paces it.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import signal
import socket
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from conftest import SHARED, kart_config
from pyrtcm import RTCMReader
from pyrtcm.rtcmtypes_core import PARSE_NONE

from av4ev_cli.errors import ExitStatus

PW = "s3cret-Pw"
MOUNT = "AV4EV"
EPOCH_S = 0.5
CAPTURE = SHARED / "rtcm" / "pygpsdata-NTRIP-USCL00CHL0.log"
# the mountpoint's source-table entry after "STR;AV4EV;" (str2str's ntripc://...:SRCTBL)
ENTRY = "Purdue GP;RTCM 3.3;1005(1),1077(1);2;GPS+GLO+GAL+BDS+QZS;SNIP;USA;40.437;-86.944;0;0;str2str;none;B;N;0;"


def capture_frames() -> list[bytes]:
    """The capture's frames, as pyrtcm's reader splits them (every one has a good CRC)."""
    assert CAPTURE.is_file(), f"the real RTCM captures are missing: {CAPTURE}"
    frames = [raw for raw, _ in RTCMReader(io.BytesIO(CAPTURE.read_bytes()), quitonerror=0, parsed=PARSE_NONE)]
    assert b"".join(frames) == CAPTURE.read_bytes() and len(frames) == 35
    return frames


def frame_type(raw: bytes) -> str:
    return str((raw[3] << 4) | (raw[4] >> 4))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Str2str:
    """A running ``str2str -out ntripc://kart:PW@:PORT/AV4EV:ENTRY``, fed the capture's epochs on stdin."""

    port: int
    frames: list[bytes]
    proc: subprocess.Popen
    epochs_fed: int = 0
    stop: threading.Event = field(default_factory=threading.Event)

    @property
    def per_epoch(self) -> Counter:
        return Counter(frame_type(f) for f in self.frames)

    def feed(self) -> None:
        """One frame per write, spread over the epoch: str2str reads whole frames, so a client that connects
        between two writes starts at a frame boundary, as at a real caster."""
        assert self.proc.stdin is not None
        gap_s = EPOCH_S / len(self.frames)
        with contextlib.suppress(BrokenPipeError, ValueError, OSError):
            while not self.stop.is_set():
                for raw in self.frames:
                    self.proc.stdin.write(raw)
                    self.proc.stdin.flush()
                    if self.stop.wait(gap_s):
                        return
                self.epochs_fed += 1


def _wait_listening(proc: subprocess.Popen, port: int, log: Path) -> None:
    end = time.monotonic() + 10
    while time.monotonic() < end:
        assert proc.poll() is None, f"str2str ended: {log.read_text(errors='replace')[-500:]}"
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return
        time.sleep(0.05)
    raise AssertionError(f"str2str does not listen on {port}: {log.read_text(errors='replace')[-500:]}")


@pytest.fixture
def str2str(tmp_path, monkeypatch) -> Iterator[Str2str]:
    """RTKLIB's str2str as the caster on a free port; stopped with SIGINT (as its help says), killed if it hangs."""
    exe = shutil.which("str2str")
    if exe is None:
        pytest.skip("RTKLIB's str2str is not installed (Debian: apt-get install rtklib)")
    frames = capture_frames()
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", PW)
    port = free_port()
    log = tmp_path / "str2str.log"
    with log.open("wb") as err:
        proc = subprocess.Popen([exe, "-out", f"ntripc://kart:{PW}@:{port}/{MOUNT}:{ENTRY}"], stdin=subprocess.PIPE,
                                stdout=subprocess.DEVNULL, stderr=err)
    caster = Str2str(port, frames, proc)
    feeder = threading.Thread(target=caster.feed, daemon=True)
    try:
        _wait_listening(proc, port, log)
        feeder.start()
        yield caster
    finally:
        caster.stop.set()
        if feeder.is_alive():
            feeder.join(2)
        with contextlib.suppress(OSError):
            proc.stdin.close()  # type: ignore[union-attr]
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def wait_until(check, timeout_s: float = 3.0) -> bool:
    end = time.monotonic() + timeout_s
    while not check() and time.monotonic() < end:
        time.sleep(0.05)
    return bool(check())


def assert_whole_epochs(n: dict, caster: Str2str) -> None:
    """The client's counters: every frame whole with a good CRC, and each of the 35 types once per epoch."""
    assert n["bad_crc_frames"] == 0 and n["framing_errors"] == 0 and n["dropped_bytes"] == 0, n
    assert set(n["by_type"]) == set(caster.per_epoch) and sum(n["by_type"].values()) == n["frames"]
    counts = n["by_type"].values()
    assert max(counts) - min(counts) <= 1  # whole epochs, but the first and last may be partial
    assert n["bytes_received"] == n["bytes_forwarded"]  # str2str sends RTCM only: every byte was in a good frame


def test_sourcetable_lists_the_mountpoint(cli, str2str):
    r = cli("ntrip", "sourcetable", f"127.0.0.1:{str2str.port}", "--origin", "40.43,-86.94", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["caster"] == f"127.0.0.1:{str2str.port}"
    (m,) = j["mountpoints"]
    assert (m["mountpoint"], m["identifier"], m["format"], m["systems"], m["country"]) == (
        MOUNT, "Purdue GP", "RTCM 3.3", "GPS+GLO+GAL+BDS+QZS", "USA")
    assert (m["lat"], m["lon"], m["vrs"]) == (40.437, -86.944, False) and 0.5 < m["distance_km"] < 1.0
    plain = cli("ntrip", "sourcetable", f"127.0.0.1:{str2str.port}", "--ntrip-version", "1")
    assert plain.code == ExitStatus.OK and "1 mountpoint(s)" in plain.out and MOUNT in plain.out, plain.err


def test_record_waypoints_forwards_whole_frames_to_the_receiver(cli, kart, str2str, tmp_path):
    emu = kart(**kart_config(pose=True, gnss_fix="rtcm"))
    r = cli("record-waypoints", "--port", emu.gnss_port, "--ntrip", f"ntrip://kart@127.0.0.1:{str2str.port}/{MOUNT}",
            "--min-fix", "gps", "--min-speed", "0", "--spacing", "0.001",  # the kart stands: its noise makes points
            "--max-duration", "3", "-o", tmp_path / "t.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    n = j["ntrip"]
    assert n["connected_times"] == 1 and n["gga_wanted"] is False and n["gga_sent"] == 0  # a single base (NMEA 0)
    assert n["frames"] >= 3 * 35, n  # about 2.5 s of 35 frames every 0.5 s
    assert_whole_epochs(n, str2str)
    assert n["receiver_diff_age_s"] is not None and n["receiver_diff_age_s"] < 1.0
    # the receiver got the frames whole, none bad; all but those that came after its port closed at the end
    # of the recording (the client stops after the receiver's reader: at most an epoch more)
    assert wait_until(lambda: emu.rtcm_stats().framing.good_frames >= n["frames"] - 35), (emu.rtcm_stats(), n)
    rx = emu.rtcm_stats()
    assert rx.framing.good_frames <= n["frames"] and rx.framing.bad_crc_frames == 0
    assert rx.framing.framing_errors == 0 and rx.framing.dropped_bytes == 0 and rx.bytes_in == rx.framing.bytes_read
    assert all(0 <= n["by_type"][t] - k <= 1 for t, k in rx.framing.by_type.items())
    assert rx.station_id == 0  # USCL00CHL0's 1005 and 1006
    quality = [row.split(",")[5] for row in (tmp_path / "t.fixes.csv").read_text().splitlines()[1:]]
    assert quality[-1] == "rtk-fixed" and quality.count("rtk-fixed") >= len(quality) - 3
    assert set(quality) <= {"gps", "rtk-fixed"}  # plain GPS until the first corrections, then fixed
    assert PW not in r.out + r.err


def test_preflight_ntrip_checks_pass(cli, kart, str2str):
    emu = kart(**kart_config(pose=True, gnss_fix="rtcm"))
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--imu-port", emu.imu_port,
            "--interface", "virtual", "--channel", emu.channel, "--duration", "1.5", "--kill-switch-tested",
            "--ntrip", f"ntrip://kart@127.0.0.1:{str2str.port}/{MOUNT}", "--json")
    assert r.code in (ExitStatus.OK, ExitStatus.FAILED), r.err
    checks = {c["name"]: c for c in r.json()["checks"]}
    for name in ("NTRIP corrections", "RTCM to receiver", "GNSS fix"):
        assert checks[name]["status"] == "PASS", checks[name]
    frames = int(checks["NTRIP corrections"]["value"].split(" frames")[0].split()[-1])
    assert frames >= 2 * 35 and "NTRIP bad frames" not in checks, checks["NTRIP corrections"]  # 70 frames/s
    assert checks["GNSS fix"]["value"].startswith("rtk-fixed")
    assert r.code == ExitStatus.OK, [c for c in checks.values() if c["status"] == "FAIL"]
    # the receiver heard them whole (all but the last epoch's, which came after preflight closed its port)
    assert wait_until(lambda: emu.rtcm_stats().framing.good_frames >= frames - 35), (emu.rtcm_stats(), frames)
    rx = emu.rtcm_stats().framing
    assert rx.bad_crc_frames == 0 and rx.framing_errors == 0 and rx.dropped_bytes == 0
