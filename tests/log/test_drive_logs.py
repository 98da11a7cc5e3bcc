"""The readers on the very logs ``av4ev drive`` writes (Foxglove SDK, protobuf): record-waypoints --bag
reads their ``foxglove.LocationFix`` GNSS fixes, whole and cut short."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli

from av4ev_cli.polyline import distance_to_polyline
from av4ev_cli.track import load_track

PURDUE = REPO / "tracks" / "purdue-gp.yaml"
PURDUE_ORIGIN = "40.437687525,-86.944410401,172.91"  # the shipped track's origin: same local frame


@pytest.fixture(scope="module")
def centre_lap(tmp_path_factory) -> Path:
    """A simulated pursuit lap plus ~20 m along the shipped centre line (given as an x,y,v race line), logged.

    At 4 m/s a lap takes about 108 s; driving past the start lets ``--auto-close`` see the loop end.
    """
    d = tmp_path_factory.mktemp("lap")
    ref = load_track(PURDUE)
    rows = [f"{x:.4f},{y:.4f},5.0" for x, y in ref.xy_m]
    (d / "centre.csv").write_text("\n".join(rows) + "\n")
    log = d / "lap.mcap"
    r = run_cli(["drive", "--mode", "pursuit", "--raceline", d / "centre.csv", "--duration", "112", "--max-speed", "4",
                 "--log", log, "--json"], cwd=d)
    assert r.code == 0, r.err
    assert r.json()["laps_completed"] == 1 and r.json()["off_track_events"] == 0
    return log


def _compare(track_file: Path) -> tuple[float, np.ndarray]:
    ref, got = load_track(PURDUE), load_track(track_file)
    return got.length_m / ref.length_m, distance_to_polyline(got.xy_m, ref.xy_m, True)


def test_record_waypoints_reads_a_drive_log(cli, tmp_path, centre_lap):
    out = tmp_path / "t.yaml"
    r = cli("record-waypoints", "--bag", centre_lap, "--auto-close", "--origin", PURDUE_ORIGIN, "-o", out, "--json")
    assert r.code == 0, r.err
    s = r.json()
    assert s["closed"] and s["rejected"]["below_min_fix"] == 0
    assert s["accepted_fixes"] > 0.9 * s["duration_s"] * 10  # 10 Hz GNSS, none lost
    ratio, dist = _compare(out)
    assert ratio == pytest.approx(1.0, abs=0.03), ratio
    assert float(np.sqrt(np.mean(dist**2))) < 0.3 and float(dist.max()) < 1.0, (dist.max(), np.mean(dist))
    assert load_track(out).closed


def test_record_waypoints_reads_a_drive_log_cut_short(cli, tmp_path, centre_lap):
    data = centre_lap.read_bytes()
    whole = cli("record-waypoints", "--bag", centre_lap, "-o", tmp_path / "w.yaml", "--json").json()
    for frac in (0.6, 0.3):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        r = cli("record-waypoints", "--bag", cut, "--origin", PURDUE_ORIGIN, "-o", tmp_path / f"c{frac}.yaml", "--json")
        assert r.code == 0, r.err
        assert "Traceback" not in r.err and "no index" in r.err
        s = r.json()
        assert 0 < s["accepted_fixes"] < whole["accepted_fixes"]
        ratio, dist = _compare(tmp_path / f"c{frac}.yaml")
        assert float(dist.max()) < 1.0  # what was read is still on the centre line
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:200])  # inside the first chunk: nothing to read
    r = cli("record-waypoints", "--bag", tiny, "-o", tmp_path / "t.yaml")
    assert r.code == 2 and "Traceback" not in r.err
    assert len(r.err.strip().splitlines()) == 1 and "--bag" in r.err and "not a readable MCAP file" in r.err
