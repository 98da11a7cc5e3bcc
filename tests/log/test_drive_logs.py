"""The readers on the very logs ``av4ev drive`` writes (Foxglove SDK, protobuf): record-waypoints --bag
reads their ``foxglove.LocationFix`` GNSS fixes, whole and cut short."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli

from av4ev_cli.errors import ExitStatus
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
    # The logged LocationFix is the main antenna's position, 0.45 m to the side on the shipped kart:
    # put it over the rear axle so that the recorded path is the driven centre line itself.
    kart = (REPO / "calibrations" / "av4ev-gokart.yaml").read_text()
    assert "  antenna_y_m: 0.45 " in kart
    (d / "kart.yaml").write_text(kart.replace("  antenna_y_m: 0.45 ", "  antenna_y_m: 0.0 "))
    log = d / "lap.mcap"
    r = run_cli(["drive", "--mode", "pursuit", "--raceline", d / "centre.csv", "--duration", "112", "--max-speed", "4",
                 "--vehicle", d / "kart.yaml", "--log", log, "--json"], cwd=d)
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["laps_completed"] == 1 and r.json()["off_track_events"] == 0
    return log


def _compare(track_file: Path) -> tuple[float, np.ndarray]:
    ref, got = load_track(PURDUE), load_track(track_file)
    return got.length_m / ref.length_m, distance_to_polyline(got.xy_m, ref.xy_m, True)


def test_record_waypoints_reads_a_drive_log(cli, tmp_path, centre_lap):
    out = tmp_path / "t.yaml"
    r = cli("record-waypoints", "--bag", centre_lap, "--auto-close", "--origin", PURDUE_ORIGIN, "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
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
        assert r.code == ExitStatus.OK, r.err
        assert "Traceback" not in r.err and "no index" in r.err
        s = r.json()
        assert 0 < s["accepted_fixes"] < whole["accepted_fixes"]
        ratio, dist = _compare(tmp_path / f"c{frac}.yaml")
        assert float(dist.max()) < 1.0  # what was read is still on the centre line
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:200])  # inside the first chunk: nothing to read
    r = cli("record-waypoints", "--bag", tiny, "-o", tmp_path / "t.yaml")
    assert r.code == ExitStatus.USAGE and "Traceback" not in r.err
    assert len(r.err.strip().splitlines()) == 1 and "--bag" in r.err and "not a readable MCAP file" in r.err


# --- tune-grass on the camera frames of a reactive drive log ---------------------------------------
@pytest.fixture(scope="module")
def reactive_log(tmp_path_factory) -> Path:
    """Ten simulated seconds of reactive driving, logged (JPEG frames at 2 Hz on /camera/image/compressed)."""
    d = tmp_path_factory.mktemp("reactive")
    log = d / "r.mcap"
    r = run_cli(["drive", "--mode", "reactive", "--duration", "10", "--log", log, "--json"], cwd=d)
    assert r.code == ExitStatus.OK, r.err
    return log


def _shipped_tau() -> float:
    from av4ev_cli.perception.calibration import load_calibration

    return float(load_calibration(REPO / "calibrations" / "oakd-bev.yaml").tau)


def test_tune_grass_reads_a_reactive_drive_log(cli, tmp_path, reactive_log):
    info = cli("log", "info", reactive_log, "--json").json()
    images = {c["topic"]: c for c in info["channels"]}["/camera/image/compressed"]
    assert images["schema"] == "foxglove.CompressedImage" and images["message_encoding"] == "protobuf"
    out = tmp_path / "copy.yaml"
    r = cli("tune-grass", reactive_log, "--calibration", "oakd-bev", "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["frames"] == images["messages"] > 0 and s["method"] == "auto"
    assert abs(s["tau"] - _shipped_tau()) <= 10.0, s["tau"]  # the rendered grass is the shipped calibration's
    from av4ev_cli.perception.calibration import load_calibration

    assert load_calibration(out).tau == pytest.approx(s["tau"])
    one = cli("tune-grass", reactive_log, "--topic", "/camera/image/compressed", "--max-frames", "2", "--json")
    assert one.code == ExitStatus.OK and one.json()["frames"] == 2
    none = cli("tune-grass", reactive_log, "--topic", "/gnss/fix")
    assert none.code == ExitStatus.USAGE and "no foxglove.CompressedImage messages on topic /gnss/fix" in none.err


def test_tune_grass_reads_a_reactive_log_cut_short(cli, tmp_path, reactive_log):
    data = reactive_log.read_bytes()
    whole = cli("tune-grass", reactive_log, "--tau", "0", "--json").json()["frames"]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    r = cli("tune-grass", cut, "--json")
    assert r.code == ExitStatus.OK, r.err
    assert 0 < r.json()["frames"] < whole
    cut.write_bytes(data[:300])
    r = cli("tune-grass", cut, "--json")
    assert r.code == ExitStatus.USAGE and "Traceback" not in r.err and len(r.err.strip().splitlines()) == 1
    assert "not a readable MCAP log" in r.err
