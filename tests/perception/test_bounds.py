"""Sizes that would eat the memory are refused before anything is allocated (issue 22, items 14 and 18):
one line naming the limit, exit 2. Each refusal is watched by tracemalloc (numpy reports its arrays to
it): none may take more than a few megabytes."""

from __future__ import annotations

import re
import tracemalloc
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.perception.calibration import MAX_BEV_SIDE_PX, MAX_RAY_SAMPLES, load_calibration

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "calibrations" / "oakd-bev.yaml"
PAIRS = ("--image-size", "1920x1080", "--image-points", "58,702 712,493 1092,493 1666,702",
         "--ground-points", "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4")
PEAK_BYTES = 64 << 20


def _one_line_exit_2(r) -> str:
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and lines[0].startswith("error:"), r.err
    assert "unexpected" not in lines[0] and "Traceback" not in r.err
    return lines[0]


def _small(run):
    """``run()`` and its result, asserting it allocated less than PEAK_BYTES on the way."""
    tracemalloc.start()
    try:
        out = run()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < PEAK_BYTES, f"{peak / 1e6:.0f} MB"
    return out


def _calibration_with(tmp_path: Path, key: str, value: str) -> Path:
    text = SHIPPED.read_text()
    new, n = re.subn(rf"^{key}: .*$", f"{key}: {value}", text, flags=re.M)
    assert n == 1, key
    path = tmp_path / f"huge-{key}.yaml"
    path.write_text(new)
    return path


HUGE = [("resolution_m_per_px", "1e-9", "max_range_m: a scan ray of 20 m at 1e-09 m"),
        ("bev_size", "[500000, 700000]", f"bev_size: at most {MAX_BEV_SIDE_PX}x{MAX_BEV_SIDE_PX} pixels"),
        ("max_range_m", "1e8", f"at most {MAX_RAY_SAMPLES} (max_range_m / resolution_m_per_px)")]


@pytest.mark.parametrize("key,value,says", HUGE)
def test_a_calibration_file_too_large_to_build_does_not_load(tmp_path, key, value, says):
    path = _calibration_with(tmp_path, key, value)
    with pytest.raises(InputError) as exc:
        _small(lambda: load_calibration(path))
    assert says in str(exc.value) and str(exc.value).startswith(str(path)) and "\n" not in str(exc.value)


@pytest.mark.parametrize("key,value,says", HUGE)
def test_perceive_and_bench_refuse_such_a_calibration(cli, tmp_path, key, value, says):
    import cv2
    import numpy as np

    path = _calibration_with(tmp_path, key, value)
    frame = tmp_path / "f.png"
    frame.write_bytes(cv2.imencode(".png", np.zeros((360, 640, 3), np.uint8))[1].tobytes())
    assert says in _one_line_exit_2(_small(lambda: cli("perceive", frame, "--calibration", path)))
    assert says in _one_line_exit_2(_small(lambda: cli("bench", "perception", "--calibration", path,
                                                       "--frames", "1")))


@pytest.mark.parametrize("args,flag,says", [
    (("--max-range", "1e8"), "--max-range, --resolution", f"at most {MAX_RAY_SAMPLES}"),
    (("--resolution", "1e-9"), "--max-range, --resolution", "give a shorter range or a coarser resolution"),
    (("--bev-size", "20000x20000"), "--bev-size", f"to {MAX_BEV_SIDE_PX}x{MAX_BEV_SIDE_PX}"),
    (("--reference-offset", "1e300,0"), "--reference-offset", "must be metres within"),
    (("--vehicle-px", "1e300,0"), "--vehicle-px", "must be BEV pixels within"),
])
def test_calibrate_bev_bounds_its_sizes(cli, tmp_path, args, flag, says):
    out = tmp_path / "c.yaml"
    line = _one_line_exit_2(_small(lambda: cli("calibrate-bev", *PAIRS, *args, "-o", out)))
    assert line.startswith(f"error: {flag}: ") and says in line and not out.exists()


def test_calibrate_bev_at_its_limits_still_fits(cli, tmp_path):
    r = cli("calibrate-bev", *PAIRS, "--bev-size", f"{MAX_BEV_SIDE_PX}x{MAX_BEV_SIDE_PX}", "--max-range", "100",
            "--resolution", "0.02", "-o", tmp_path / "c.yaml")
    assert r.code == ExitStatus.OK, r.err
    cal = load_calibration(tmp_path / "c.yaml")
    assert cal.bev_size == (MAX_BEV_SIDE_PX, MAX_BEV_SIDE_PX) and cal.max_range_m / cal.resolution_m_per_px == 5000


def test_bench_perception_bounds_the_frame_it_renders(cli):
    line = _one_line_exit_2(_small(lambda: cli("bench", "perception", "--size", "7680x4320", "--frames", "1")))
    assert line == "error: --size: at most 8294400 pixels (3840x2160) can be rendered, got 7680x4320"


def test_raceline_compare_bounds_its_step(cli, tmp_path):
    line = tmp_path / "centre.csv"
    line.write_text("\n".join(f"{x:.3f},{y:.3f}" for x, y in _circle(50.0, 300)) + "\n")
    track = tmp_path / "ring.csv"
    track.write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + "\n".join(
        f"{x:.3f},{y:.3f},3.0,3.0" for x, y in _circle(50.0, 300)) + "\n")
    msg = _one_line_exit_2(_small(lambda: cli("raceline", "compare", track, line, "--step", "1e-6")))
    assert msg.startswith("error: --step: step 1e-06 m is too fine") and "use at least" in msg
    assert cli("raceline", "compare", track, line, "--step", "0.5").code == ExitStatus.OK


def _circle(radius_m: float, n: int) -> list[tuple[float, float]]:
    import math

    return [(radius_m * math.cos(2 * math.pi * k / n), radius_m * math.sin(2 * math.pi * k / n)) for k in range(n)]


def test_preflight_fails_the_loads_check_of_such_a_calibration(cli, kart, tmp_path):
    from av4ev_cli.emulate.emulator import pose_sensors
    from av4ev_cli.track import load_track
    from av4ev_cli.vehicle import load_vehicle

    sensors = pose_sensors(load_track(REPO / "tracks" / "purdue-gp.yaml"),
                           load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml"), gnss=True, imu=True)
    emu = kart(**sensors)
    path = _calibration_with(tmp_path, "resolution_m_per_px", "1e-9")
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--imu-port", emu.imu_port,
            "--interface", "virtual", "--channel", emu.channel, "--duration", "1.5", "--json", "--kill-switch-tested",
            "--calibration", path)
    assert r.code == ExitStatus.FAILED, r.err
    checks = {c["name"]: c for c in r.json()["checks"]}
    assert checks["calibration file"]["status"] == "FAIL" and checks["calibration file"]["value"] == "does not load"
    assert "a scan ray of 20 m at 1e-09 m" in checks["calibration file"]["hint"]
