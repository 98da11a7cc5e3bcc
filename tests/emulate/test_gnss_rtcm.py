"""The emulated GNSS receiver takes RTCM 3 on its pty: real captures written through pyserial, the counts
checked against pyrtcm's own, ``gnss_fix="rtcm"`` following the corrections' age, GGA field 13/14 read back
through the project's NMEA parser; and one run through processes: caster -> record-waypoints -> emulate."""

from __future__ import annotations

import datetime as dt
import io
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pynmea2
import pytest
import serial
from pyrtcm import RTCMParseError, RTCMReader
from pyrtcm.rtcmhelpers import calc_crc24q
from pyrtcm.rtcmtypes_core import PARSE_NONE

from av4ev_cli.emulate.emulator import pose_sensors
from av4ev_cli.errors import ExitStatus
from av4ev_cli.gnss import nmea_write
from av4ev_cli.gnss.fix import Fix, FixQuality
from av4ev_cli.gnss.nmea import NmeaStreamParser, parse_bytes
from av4ev_cli.plant import PlantParams
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
from _caster import Caster  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PW = "s3cret-Pw"
FIXED_S, FLOAT_S = 0.4, 0.8  # short ages: the fall-back is seen within a second


def capture(shared_data: Path, name: str) -> bytes:
    p = shared_data / "rtcm" / name
    if not p.is_file():
        pytest.skip(f"{p} not found")
    return p.read_bytes()


def pyrtcm_counts(data: bytes) -> tuple[list[bytes], int, Counter]:
    """pyrtcm's own reading: the good frames (its full parse checks the CRC), the bad-CRC count and the
    types of the good frames it decodes."""
    good: list[bytes] = []
    bad = 0
    types: Counter = Counter()
    for raw, _ in RTCMReader(io.BytesIO(data), quitonerror=0, parsed=PARSE_NONE):
        try:
            types[RTCMReader.parse(raw).identity.split("_")[0]] += 1
        except RTCMParseError:
            bad += 1
            continue
        except Exception:  # noqa: BLE001 - pyrtcm cannot decode this payload (1302); the frame is good
            pass
        good.append(raw)
    return good, bad, types


@pytest.fixture
def receiver(kart):
    """An emulator with only the GNSS pty (solution from ``gnss_fix``), and the laptop's pyserial port on it."""
    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    opened: list[serial.Serial] = []

    def _start(**kw):
        emu = kart(params=PlantParams.from_vehicle(veh), slcan_pty=False, mcs_pty=False, seed=1,
                   **pose_sensors(track, veh, gnss=True, imu=False), **kw)
        port = serial.Serial(emu.gnss_port, 115200, timeout=0.05, write_timeout=2.0)
        opened.append(port)
        return emu, port

    yield _start
    for p in opened:
        p.close()


def wait_counts(emu, total: int, timeout_s: float = 5.0):
    end = time.monotonic() + timeout_s
    while True:
        st = emu.rtcm_stats()
        if st.framing.good_frames + st.framing.bad_crc_frames >= total or time.monotonic() > end:
            break
        time.sleep(0.02)
    time.sleep(0.1)  # anything beyond the expected frames would show here
    return emu.rtcm_stats()


@pytest.mark.parametrize("name", ["pygpsdata-RTCM3.log", "pygpsdata-MIXED-RTCM3BADCRC.log",
                                  "pygpsdata-NTRIP-1300-1302.log", "pygpsdata-NTRIP-USCL00CHL0.log"])
def test_counts_equal_pyrtcms_own(shared_data, receiver, name):
    data = capture(shared_data, name)
    good, bad, types = pyrtcm_counts(data)
    emu, port = receiver(gnss_fix="rtcm")
    t0 = time.monotonic()
    for i in range(0, len(data), 300):  # as corrections arrive: a few hundred bytes at a time
        port.write(data[i:i + 300])
    st = wait_counts(emu, len(good) + bad)
    assert st.framing.good_frames == len(good) and st.framing.bad_crc_frames == bad
    last_end = data.rfind(good[-1]) + len(good[-1])  # bytes after the last frame wait for the next one
    assert st.bytes_in == len(data) and st.framing.dropped_bytes == last_end - sum(map(len, good))
    assert all(st.framing.by_type[k] == v for k, v in types.items()) and sum(st.framing.by_type.values()) == len(good)
    assert st.framing.last_frame_mono is not None and st.framing.last_frame_mono >= t0
    assert st.station_id == (0 if "1005" in types else None)


def test_a_writer_never_blocks_and_a_laptop_can_come_back(shared_data, receiver):
    data = capture(shared_data, "pygpsdata-NTRIP-1300-1302.log")
    good, _, _ = pyrtcm_counts(data)
    emu, port = receiver(gnss_fix="fixed")  # corrections are read in every mode
    port.write(data * 10)  # 220 kB: far more than a pty buffers; before, the writer blocked here
    assert wait_counts(emu, 10 * len(good)).framing.good_frames == 10 * len(good)
    port.close()  # the laptop goes away and comes back
    with serial.Serial(emu.gnss_port, 115200, timeout=0.05, write_timeout=2.0) as again:
        again.write(data)
        assert wait_counts(emu, 11 * len(good)).framing.good_frames == 11 * len(good)


def read_fixes(port: serial.Serial, seconds: float) -> list[Fix]:
    """The receiver's fixes over ``seconds``, through the project's NMEA parser."""
    parser = NmeaStreamParser()
    out: list[Fix] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out.extend(parser.feed(port.read(4096)))
    return out


def test_rtcm_fix_follows_the_corrections_and_falls_back(shared_data, receiver):
    data = capture(shared_data, "pygpsdata-RTCM3.log")
    emu, port = receiver(gnss_fix="rtcm", rtcm_fixed_age_s=FIXED_S, rtcm_float_age_s=FLOAT_S)
    port.reset_input_buffer()
    before = read_fixes(port, 0.4)
    assert before and all(f.quality == FixQuality.GPS and f.diff_age_s is None for f in before)
    assert all(f.sats == 8 and f.sigma_m is not None and f.sigma_m > 0.5 for f in before)  # metre-level
    port.write(data)  # one burst of corrections, then nothing
    after = read_fixes(port, 1.4)
    qualities = [f.quality for f in after]
    runs = [q for i, q in enumerate(qualities) if i == 0 or q != qualities[i - 1]]
    assert runs[-3:] == [FixQuality.RTK_FIXED, FixQuality.RTK_FLOAT, FixQuality.GPS]
    assert runs[:-3] in ([], [FixQuality.GPS])  # an epoch or two may go out before the frames are read
    aged = [f for f in after if f.diff_age_s is not None]
    assert len(aged) >= len(after) - 2  # GGA field 13 is filled once corrections came, in every solution
    for f in aged:  # the age in GGA is the one the solution was chosen by (written to 0.1 s)
        assert f.diff_age_s is not None
        if f.quality == FixQuality.RTK_FIXED:
            assert f.diff_age_s <= FIXED_S + 0.05 and f.sigma_m is not None and f.sigma_m < 0.05
        elif f.quality == FixQuality.RTK_FLOAT:
            assert FIXED_S - 0.05 <= f.diff_age_s <= FLOAT_S + 0.05
        else:
            assert f.diff_age_s >= FLOAT_S - 0.05
    ages = [f.diff_age_s for f in aged if f.diff_age_s is not None]
    assert ages == sorted(ages) and ages[-1] >= 1.0  # the age grows while no corrections come
    port.write(data)  # corrections again: back to RTK fixed
    again = read_fixes(port, 0.4)
    assert again[-1].quality == FixQuality.RTK_FIXED and again[-1].diff_age_s is not None
    assert again[-1].diff_age_s < FIXED_S


def test_gga_station_id_from_a_1005(shared_data, receiver):
    base = next(raw for raw in pyrtcm_counts(capture(shared_data, "pygpsdata-RTCM3.log"))[0]
                if RTCMReader.parse(raw).identity == "1005")
    b = bytearray(base[:-3])  # the same 1005 from station 1234 (12-bit DF003 after the message number)
    b[4], b[5] = (b[4] & 0xF0) | (1234 >> 8), 1234 & 0xFF
    frame = bytes(b) + calc_crc24q(bytes(b)).to_bytes(3, "big")
    emu, port = receiver(gnss_fix="fixed")
    port.reset_input_buffer()
    assert all(f.diff_age_s is None for f in read_fixes(port, 0.3))  # no corrections yet: fields 13/14 empty
    port.write(frame)
    time.sleep(0.25)
    port.reset_input_buffer()
    text = b""
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        text += port.read(4096)
    ggas = [pynmea2.parse(ln) for ln in text.decode("ascii", "replace").split("\r\n")[1:-1] if "GGA," in ln]
    assert ggas and {g.ref_station_id for g in ggas} == {"1234"}
    assert emu.rtcm_stats().station_id == 1234
    assert all(g.gps_qual == 4 for g in ggas)  # "fixed" stays RTK fixed whatever comes in


def test_gga_diff_age_round_trip_through_the_parser():
    t = dt.datetime(2026, 5, 1, 14, 0, 0, 500000, tzinfo=dt.UTC)
    for age, sid, want_age, want_sid in ((1.44, 23, 1.4, "0023"), (0.0, None, 0.0, "0000"), (None, None, None, "")):
        data = nmea_write.epoch(t, 40.437, -86.944, 190.0, FixQuality.RTK_FIXED, sigma_m=0.01, diff_age_s=age,
                                station_id=sid)
        fixes, stats = parse_bytes(data)
        assert len(fixes) == 1 and stats.bad_checksum == 0
        assert fixes[0].diff_age_s == want_age and fixes[0].quality == FixQuality.RTK_FIXED
        gga = pynmea2.parse(data.decode().split("\r\n")[1], check=True)
        assert gga.ref_station_id == want_sid
    none = nmea_write.gga(t, None, None, 0.0, FixQuality.NONE, diff_age_s=12.0)  # no fix, old corrections
    assert parse_bytes((none + "\r\n").encode())[0][0].diff_age_s == 12.0


def test_emulate_and_record_waypoints_with_ntrip_through_processes(shared_data, tmp_path):
    """The caster serves a capture; record-waypoints forwards its good frames to the emulator's GNSS pty;
    the emulator (--gnss-fix rtcm) turns RTK fixed, and both count the same frames."""
    data = capture(shared_data, "pygpsdata-MIXED-RTCM3BADCRC.log")
    good, bad, _ = pyrtcm_counts(data)
    caster = Caster(data)
    env = {**os.environ, "PYTHONPATH": str(REPO), "AV4EV_NTRIP_PASSWORD": PW, "AV4EV_CONFIG_DIR": str(tmp_path)}
    link = tmp_path / "gnss"
    emu = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "emulate", "--gnss-link", str(link), "--gnss-fix",
                            "rtcm", "--duration", "20"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 10
        while not link.is_symlink():
            assert emu.poll() is None and time.monotonic() < end, "the emulator did not start"
            time.sleep(0.02)
        rec = subprocess.run([sys.executable, "-m", "av4ev_cli", "record-waypoints", "--port", str(link), "--ntrip",
                              f"ntrip://kart@127.0.0.1:{caster.port}/VRS1", "--min-fix", "gps", "--min-speed", "0",
                              "--spacing", "0.001",  # the kart stands: its ~1 cm noise makes the points
                              "--max-duration", "1.2", "-o", str(tmp_path / "t.yaml"), "--json"],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=30)
        emu.send_signal(signal.SIGTERM)  # stopped as at the track: it still says what it heard
        _, emu_err = emu.communicate(timeout=10)
    finally:
        caster.stop()
        if emu.poll() is None:
            emu.kill()
            emu.wait()
    assert rec.returncode == ExitStatus.OK, rec.stderr
    assert emu.returncode == ExitStatus.SIGTERM, emu_err
    j = json.loads(rec.stdout)
    n = j["ntrip"]
    assert n["frames"] == len(good) and n["bad_crc_frames"] == bad == 1  # the client drops the bad frame
    assert f"RTCM frames received: {n['frames']} good, 0 bad CRC" in emu_err
    assert n["receiver_diff_age_s"] is not None and n["receiver_diff_age_s"] < 5.0  # the emulator's GGA field 13
    rows = (tmp_path / "t.fixes.csv").read_text().splitlines()
    quality = [r.split(",")[5] for r in rows[1:]]
    assert quality[-1] == "rtk-fixed" and quality.count("rtk-fixed") >= len(quality) - 3
    assert set(quality) <= {"gps", "rtk-fixed"}  # plain GPS until the first corrections, then fixed
    assert PW not in rec.stdout + rec.stderr + emu_err


def test_input_waits_through_eio_while_no_laptop_has_the_port(shared_data):
    """With no one on the slave side the master reads EIO: the reader waits, then frames the next client's bytes."""
    import tty

    from av4ev_cli.emulate.rtcm_in import RtcmInput

    data = capture(shared_data, "pygpsdata-RTCM3.log")
    good, _, _ = pyrtcm_counts(data)
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    os.close(slave)  # nobody has the port open: reads of the master fail with EIO
    with pytest.raises(OSError) as e:
        os.read(master, 10)
    assert e.value.errno == 5  # EIO
    rx = RtcmInput(master, poll_s=0.02)
    rx.start()
    try:
        time.sleep(0.2)  # the thread goes through EIO a few times and keeps going
        with serial.Serial(name, 115200, timeout=0.05, write_timeout=2.0) as port:
            port.write(data)
            end = time.monotonic() + 3
            while rx.snapshot().framing.good_frames < len(good) and time.monotonic() < end:
                time.sleep(0.02)
        assert rx.snapshot().framing.good_frames == len(good) and rx._thread is not None and rx._thread.is_alive()
    finally:
        t0 = time.monotonic()
        rx.close()
        assert time.monotonic() - t0 < 0.5 and rx._thread is not None and not rx._thread.is_alive()
        os.close(master)
