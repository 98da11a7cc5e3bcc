"""``record-waypoints --gpsd`` against the real gpsd (Debian's 3.22), fed by ``gpsfake`` (issue 22, item 8).

gpsfake starts its own gpsd on a free port and feeds it a log through a pty: the real captures of
shared/data/nmea (comment lines start with ``#``, which gpsfake skips) and a lap the project's receiver
model writes. Each recording is compared with the same log read by ``--nmea-file``: the heights are in
one datum (above the ellipsoid), the receiver's GST beats gpsd's HDOP estimate, satellites come from
gpsd's SKY. The tests skip, with one reason, only where gpsd or gpsfake is not installed
(``apt-get install gpsd gpsd-clients``).
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import re
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus
from av4ev_cli.gnss.receiver_model import SimSettings, simulate
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import load_track

GPSD = shutil.which("gpsd", path=os.environ.get("PATH", "") + os.pathsep + "/usr/sbin")
GPSFAKE = shutil.which("gpsfake")
pytestmark = pytest.mark.skipif(GPSD is None or GPSFAKE is None,
                                reason="the real gpsd and gpsfake are not installed (apt-get install gpsd gpsd-clients)")
CYCLE_S = 0.002  # gpsfake's pause between sentences
MIN_FEED_S = 6.0  # a short log is fed slower: gpsd needs about a second to sync to a new device


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def gpsfake(log: Path, cycle_s: float = CYCLE_S) -> Iterator[str]:
    """A real gpsd fed ``log`` once by gpsfake, at ``HOST:PORT`` (yielded); stopped by its process group."""
    port = _free_port()
    proc = subprocess.Popen([str(GPSFAKE), "-P", str(port), "-1", "-q", "-c", str(cycle_s), str(log)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 20.0
        while True:
            if proc.poll() is not None:
                pytest.fail(f"gpsfake ended before gpsd listened: {proc.stderr.read().decode(errors='replace')}")
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
                break
            if time.monotonic() > deadline:
                pytest.fail("gpsd did not listen within 20 s")
            time.sleep(0.1)
        yield f"127.0.0.1:{port}"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)  # gpsfake and the gpsd it started: the group is its PID
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        if proc.stderr is not None:
            proc.stderr.close()


def _rows(csv_path: Path) -> dict[float, dict[str, str]]:
    """The fixes CSV's rows by time of day (s; gpsd's dates of old captures are off by a GPS week rollover)."""
    out = {}
    for row in csv.DictReader(io.StringIO(csv_path.read_text())):
        m = re.search(r"(\d\d):(\d\d):(\d\d(?:\.\d+)?)Z?$", row["utc"])
        assert m, row["utc"]
        out[round(int(m[1]) * 3600 + int(m[2]) * 60 + float(m[3]), 2)] = row
    return out


def _both(cli, tmp_path: Path, log: Path, *args: str, cycle_s: float = CYCLE_S):
    """The same log recorded through ``--nmea-file`` and through gpsd: (file run, gpsd run) as (json, rows).
    The gpsd run lasts as long as gpsfake feeds the log (its packets at ``cycle_s`` each and gpsfake's
    own time per packet, about 0.2 ms here), and 4 s more."""
    packets = log.read_bytes().count(b"\n")
    cycle_s = max(cycle_s, MIN_FEED_S / packets)
    runs = []
    for name in ("file", "gpsd"):
        out = tmp_path / f"{name}.yaml"
        if name == "file":
            r = cli("record-waypoints", "--nmea-file", log, "-o", out, "--json", *args)
        else:
            with gpsfake(log, cycle_s) as address:
                r = cli("record-waypoints", "--gpsd", address, "-o", out, "--json", "--max-duration",
                        f"{packets * (cycle_s + 0.0005) * 1.2 + 4.0:.1f}", *args)
        assert r.code in (ExitStatus.OK, ExitStatus.FAILED), r.err  # a boat or a mast: no loop, maybe no track
        csv_path = tmp_path / f"{name}.fixes.csv"
        runs.append((r.json(), _rows(csv_path) if csv_path.exists() else {}))
    return runs


def _matched(file_rows: dict, gpsd_rows: dict, least: int) -> list[tuple[dict, dict]]:
    both = [(file_rows[t], gpsd_rows[t]) for t in sorted(set(file_rows) & set(gpsd_rows))]
    assert len(both) >= least, (len(file_rows), len(gpsd_rows), len(both))
    return both


@pytest.mark.parametrize("name,least,deg,alt_m", [
    ("skytraq-dgps.log", 20, 1e-8, 2e-3),  # GST in the stream: gpsd's GST report is the receiver's sigma
    ("ublox-zed-f9p_hpg1.11.log", 200, 1e-6, 0.11),  # gpsd switches the F9P to UBX: the positions are UBX's
    ("bundg_zeus_9.log", 60, 5e-5, 2e-3),  # a chart plotter on a moving boat: gpsd takes RMC's position too
    ("haicom-305N.log", 20, 1e-8, 2e-3),  # SiRF-II: no fix, then a fix
])
def test_a_real_capture_through_gpsd_gives_the_files_heights(cli, tmp_path, shared_data, name, least, deg, alt_m):
    log = shared_data / "nmea" / name
    (sf, file_rows), (sg, gpsd_rows) = _both(cli, tmp_path, log, "--min-fix", "gps", "--spacing", "2")
    pairs = _matched(file_rows, gpsd_rows, least)
    for k, (a, b) in enumerate(pairs):
        assert abs(float(a["lat_deg"]) - float(b["lat_deg"])) < deg
        if a["alt_m"] and b["alt_m"]:  # gpsd's 2D report of an epoch has none
            # gpsd's first report of a session may use its own geoid model (1.9 m off at Bend, OR)
            assert float(a["alt_m"]) == pytest.approx(float(b["alt_m"]), abs=3.0 if k == 0 else alt_m)
    assert sum(bool(a["alt_m"] and b["alt_m"]) for a, b in pairs) >= least // 2  # compared above
    assert sf["origin"]["alt"] is not None and sg["origin"]["alt"] is not None  # above the ellipsoid, both
    if name.startswith("skytraq"):
        assert all(a["sigma_source"] == "receiver" for a, _ in pairs)
        own = [(a, b) for a, b in pairs if b["sigma_source"] == "receiver"]
        assert len(own) >= 0.9 * len(pairs)
        assert all(float(a["sigma_m"]) == pytest.approx(float(b["sigma_m"]), abs=1e-3) for a, b in own)
        assert sum(b["sats"] not in ("", "0") for _, b in pairs) >= 0.9 * len(pairs)  # from gpsd's SKY
    else:
        assert all(b["sigma_source"] in ("estimate", "") for _, b in pairs)  # no GST: gpsd's HDOP figure
        assert all(a["sigma_source"] == "" for a, _ in pairs)
    assert sg["gpsd"]["bad_lines"] == 0


def test_a_gga_without_separation_has_no_height_from_the_file_and_gpsds_model_height(cli, tmp_path, shared_data):
    """The Telit HE910 leaves GGA's geoid separation empty: the file gives no altitude (its datum is not
    known); gpsd fills the separation from its own geoid model (about 44 m at Brussels)."""
    (sf, file_rows), (sg, gpsd_rows) = _both(cli, tmp_path, shared_data / "nmea" / "telit-he910.log",
                                             "--min-fix", "gps")
    assert file_rows and all(not row["alt_m"] for row in file_rows.values())
    assert sf["origin"]["alt"] is None
    msl = 109.44  # $GPGGA,105153.71,...,109.44,M,,M,,
    heights = [float(row["alt_m"]) for row in gpsd_rows.values() if row["alt_m"]]
    assert heights and all(35.0 < h - msl < 55.0 for h in heights[:5])
    assert sg["origin"]["alt"] == pytest.approx(heights[0])


def test_a_synthetic_lap_through_gpsd_closes_like_the_file(cli, tmp_path):
    """The receiver model's lap of purdue-gp (GGA, RMC, GST, GSA/GSV at 10 Hz, one RTK-float stretch)
    closes through gpsd as it does from the file, in the same datum, with the receiver's sigma and
    satellites. The kart stands 20 s first: gpsd takes a moment to sync to a new device."""
    track = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    lap = tmp_path / "lap.nmea"
    lap.write_bytes(b"".join(e for _, e in simulate(track, SimSettings(stand_s=20.0, with_sky=True))))
    (sf, file_rows), (sg, gpsd_rows) = _both(cli, tmp_path, lap, "--auto-close", cycle_s=0.001)
    assert sf["closed"] and sg["closed"] and sg["ended"] == "loop closed"
    assert sg["length_m"] == pytest.approx(sf["length_m"], rel=0.005)
    assert sg["length_m"] == pytest.approx(track.length_m, rel=0.01)
    assert sg["origin"]["alt"] == pytest.approx(sf["origin"]["alt"], abs=1e-3)
    assert sf["origin"]["alt"] == pytest.approx(track.origin.alt_m + 1.0, abs=1e-3)  # the antenna 1 m up
    rows = list(gpsd_rows.values())
    own = [r for r in rows if r["sigma_source"] == "receiver"]
    assert len(own) >= 0.95 * len(rows)
    assert {r["quality"] for r in rows} == {"rtk-fixed", "rtk-float"}
    # gpsd 3.22 sends an epoch's GST report after its TPV: a TPV has the GST of the epoch before, so
    # the sigma follows the fix type one epoch late (at the two ends of the RTK-float stretch)
    want = {"rtk-fixed": 0.01, "rtk-float": 0.15}
    late = [r for r in own if float(r["sigma_m"]) != pytest.approx(want[r["quality"]], abs=2e-3)]
    assert len(late) <= 2 and all(float(r["sigma_m"]) == pytest.approx(0.01, abs=2e-3) or
                                  float(r["sigma_m"]) == pytest.approx(0.15, abs=2e-3) for r in late)
    # SKY's uSat (none before the first SKY); a loaded machine may get a SKY gpsd assembled from part of
    # an epoch's GSA/GSV (seen: 6 satellites), so a few are allowed
    fixed = [r["sats"] for r in rows if r["quality"] == "rtk-fixed"]
    assert fixed.count("18") >= 0.97 * len(fixed) and fixed.count("") <= 3
    pairs = _matched(file_rows, gpsd_rows, 0.9 * len(file_rows) - 250)  # gpsd misses a few seconds at the start
    assert all(float(a["alt_m"]) == pytest.approx(float(b["alt_m"]), abs=2e-3) for a, b in pairs if b["alt_m"])
    assert sg["gpsd"]["bad_lines"] == 0
