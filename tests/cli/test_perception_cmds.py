"""calibrate-bev, perceive, tune-grass and bench perception through the command line."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "perception"))

from _scenes import CAL_FILE, HARD, calibration, frame, textures, write_mcap  # noqa: E402

from av4ev_cli.errors import ExitStatus
from av4ev_cli.perception.render import Scene, render  # noqa: E402

IMG_PTS = "58,702 712,493 1092,493 1666,702"
GND_PTS = "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4"


def _png(path: Path, img: np.ndarray) -> Path:
    import cv2

    path.write_bytes(cv2.imencode(".png", img)[1].tobytes())
    return path


def _one_line_exit_2(r) -> str:
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.err, r.err
    return lines[0]


@pytest.fixture
def scene_640(shared_data, tmp_path):
    f, m = frame(shared_data, "everything")
    return _png(tmp_path / "frame.png", f), m


# --- calibrate-bev ---------------------------------------------------------------
def test_calibrate_bev_writes_a_calibration_like_the_shipped_one(cli, tmp_path):
    out = tmp_path / "mine.yaml"
    r = cli("calibrate-bev", "--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS,
            "-o", out, "--preview", tmp_path / "bev.png", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    for key in ("homography", "rms_px", "rms_m", "image_size", "bev_size", "resolution_m_per_px", "output"):
        assert key in j
    assert j["image_size"] == [1920, 1080] and j["bev_size"] == [500, 700] and j["resolution_m_per_px"] == 0.04
    assert j["rms_px"] < 1e-3 and j["method"] == "exact" and j["vehicle_px"] == [250.0, 699.0]
    assert np.allclose(j["homography"], calibration().H, rtol=1e-6, atol=1e-9)
    from av4ev_cli.perception.calibration import load_calibration

    mine = load_calibration(out)
    assert np.allclose(mine.H, calibration().H, rtol=1e-6, atol=1e-9) and mine.reference_offset_m == (0.2, 0.0)
    assert (tmp_path / "bev.png").stat().st_size > 1000
    # An existing output needs --force.
    r = cli("calibrate-bev", "--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS,
            "-o", out)
    assert "add --force" in _one_line_exit_2(r)
    r = cli("calibrate-bev", "--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS,
            "-o", out, "--force")
    assert r.code == ExitStatus.OK


@pytest.mark.parametrize("args, expect", [
    (["--image-size", "1920x1080", "--image-points", "58,702 712,493 1092,493", "--ground-points",
      "3,2 12,2 12,-2"], "at least 4"),
    (["--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points",
      "3.048,2.6 3.048,2.6 12.192,-2.4 3.048,-2.4"], "the same"),
    (["--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", "3,2.6 6,2.6 9,2.6 3,-2.4"],
     "one line"),
    (["--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points",
      "3.048,2.6 12.192,2.6 3.048,-2.4 12.192,-2.4"], "horizon"),
    (["--image-size", "640x360", "--image-points", IMG_PTS, "--ground-points", GND_PTS], "outside the 640x360"),
    (["--image-points", IMG_PTS, "--ground-points", GND_PTS], "IMAGE"),
    (["--image-size", "1920x1080", "--image-points", "1,2,3", "--ground-points", GND_PTS], "--image-points"),
    (["--image-size", "axb", "--image-points", IMG_PTS, "--ground-points", GND_PTS], "--image-size"),
    (["--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS, "--resolution", "nan"],
     "--resolution"),
])
def test_calibrate_bev_refuses_degenerate_input(cli, args, expect):
    assert expect in _one_line_exit_2(cli("calibrate-bev", *args))


def test_calibrate_bev_image_size_contradicts_the_image(cli, tmp_path):
    img = _png(tmp_path / "f.png", np.zeros((720, 1280, 3), np.uint8))
    line = _one_line_exit_2(cli("calibrate-bev", img, "--image-size", "1920x1080", "--image-points", IMG_PTS,
                                "--ground-points", GND_PTS))
    assert "contradicts" in line


def test_calibrate_bev_checkerboard(cli, shared_data, tmp_path):
    grass, asphalt = textures(shared_data)
    f, _ = render(calibration(), 1280, 720, grass, asphalt, Scene(seed=5, board=(7, 5, 0.15, 2.6, 0.45, 0.0)),
                  supersample=1)
    img = _png(tmp_path / "board.png", f)
    r = cli("calibrate-bev", img, "--checkerboard", "7x5", "--square", "0.15", "--board-origin", "2.6,0.45,0",
            "-o", tmp_path / "b.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["n_points"] == 35 and j["rms_px"] < 0.5 and j["rms_m"] < 0.005
    r = cli("calibrate-bev", img, "--checkerboard", "9x6", "--square", "0.15", "--board-origin", "2.6,0.45")
    assert "no 9x6 checkerboard" in _one_line_exit_2(r)
    r = cli("calibrate-bev", img, "--checkerboard", "7x5", "--square", "0.15")
    assert "--board-origin" in _one_line_exit_2(r)


# --- perceive --------------------------------------------------------------------
def test_perceive_json_and_overlay(cli, scene_640, tmp_path):
    img, _ = scene_640
    r = cli("perceive", img, "--overlay", tmp_path / "ov.png", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert len(j["angles_rad"]) == len(j["ranges_m"]) == len(j["status"]) == 361
    assert set(j["status"]) <= {"hit", "free", "unseen"} and "hit" in j["status"]
    assert j["ranges_m"][0] is None and j["status"][0] == "unseen"
    assert j["tau"] == calibration().tau and j["time_ms"] > 0
    assert (tmp_path / "ov.png").stat().st_size > 1000
    r = cli("perceive", img, "--overlay", tmp_path / "ov.png")
    assert "add --force" in _one_line_exit_2(r)
    r = cli("perceive", img, "--tau", "5", "--json")
    assert r.json()["tau"] == 5.0


def test_perceive_bad_images(cli, tmp_path):
    import cv2

    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    good = cv2.imencode(".jpg", np.zeros((360, 640, 3), np.uint8))[1].tobytes()
    trunc = tmp_path / "trunc.jpg"
    trunc.write_bytes(good[: len(good) // 2])
    junk = tmp_path / "junk.png"
    junk.write_bytes(bytes(range(256)) * 20)
    wrong = _png(tmp_path / "square.png", np.zeros((480, 640, 3), np.uint8))
    for path, msg in ((empty, "empty"), (trunc, "truncated"), (junk, "not an image"), (wrong, "aspect ratio"),
                      (tmp_path / "missing.png", "not found")):
        line = _one_line_exit_2(cli("perceive", path))
        assert msg in line and str(path.name) in line


def test_perceive_bad_calibration_files(cli, scene_640, tmp_path):
    img, _ = scene_640
    text = CAL_FILE.read_text()
    for name, bad in (("nan", text.replace("tau: -7.0", "tau: .nan")),
                      ("size", text.replace("bev_size: [500, 700]", "bev_size: [500]")),
                      ("typo", text + "\ntaux: 3\n"),
                      ("empty", "")):
        p = tmp_path / f"{name}.yaml"
        p.write_text(bad)
        line = _one_line_exit_2(cli("perceive", img, "--calibration", p))
        assert str(p) in line
    line = _one_line_exit_2(cli("perceive", img, "--calibration", "no-such-calibration"))
    assert "no calibration of that name" in line


# --- tune-grass ------------------------------------------------------------------
def _frames_with_masks(shared_data, tmp_path, names=None):
    imgs, masks = tmp_path / "frames", tmp_path / "masks"
    imgs.mkdir()
    masks.mkdir()
    for n in names or sorted(HARD):
        f, m = frame(shared_data, n)
        _png(imgs / f"{n}.png", f)
        _png(masks / f"{n}.png", np.repeat(m[..., None], 3, axis=2))
    return imgs, masks


def test_tune_grass_with_masks_reaches_iou_095_and_updates_the_file(cli, shared_data, tmp_path):
    imgs, masks = _frames_with_masks(shared_data, tmp_path)
    cal = tmp_path / "kart.yaml"
    cal.write_text(CAL_FILE.read_text().replace("tau: -7.0", "tau: 30.0"))
    r = cli("tune-grass", imgs, "--masks", masks, "--calibration", cal, "-o", cal, "--range", "-30:40",
            "--exposure-us", "8000", "--white-balance", "5500", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["method"] == "masks" and j["mean_iou"] >= 0.95 and j["frames"] == len(HARD)
    assert len(j["table"]) == 71 and {"tau", "iou", "precision", "recall"} <= set(j["table"][0])
    assert j["output"] == str(cal) and j["updated"] is True
    text = cal.read_text()
    assert f"tau: {j['tau']}" in text and "# AV4EV BEV calibration" in text  # comments kept
    assert "u = u0 - y / resolution_m_per_px" in text
    from av4ev_cli.perception.calibration import load_calibration

    new = load_calibration(cal)
    assert new.tau == j["tau"] and new.camera_controls.exposure_us == 8000.0
    assert new.camera_controls.white_balance_k == 5500.0 and not new.camera_controls.auto_exposure
    assert np.allclose(new.H, calibration().H)  # everything else kept


def test_tune_grass_table_on_the_terminal(cli, shared_data, tmp_path):
    imgs, masks = _frames_with_masks(shared_data, tmp_path, ["hard-shadows", "brown-patches"])
    r = cli("tune-grass", str(imgs / "*.png"), "--masks", masks, "--range", "-20:20:2")
    assert r.code == ExitStatus.OK, r.err
    assert "mean IoU" in r.err and "precision" in r.err and "recall" in r.err


def test_tune_grass_auto_with_sheet_and_a_new_file(cli, shared_data, tmp_path):
    imgs, _ = _frames_with_masks(shared_data, tmp_path, ["everything", "dim-blue-cast"])
    out = tmp_path / "new.yaml"
    r = cli("tune-grass", imgs, "--sheet", tmp_path / "sheet.png", "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["method"] == "auto" and j["mean_iou"] is None and len(j["table"]) == 5
    assert -40 < j["tau"] < 40 and (tmp_path / "sheet.png").stat().st_size > 10_000
    from av4ev_cli.perception.calibration import load_calibration

    assert load_calibration(out).tau == j["tau"]
    r = cli("tune-grass", imgs, "--sheet", tmp_path / "sheet.png")
    assert "add --force" in _one_line_exit_2(r)
    r = cli("tune-grass", imgs, "--tau", "3", "--json")
    assert r.json()["tau"] == 3.0 and r.json()["method"] == "pinned"


def test_tune_grass_reads_compressed_images_from_mcap(cli, shared_data, tmp_path):
    frames = [frame(shared_data, n)[0] for n in ("everything", "hard-shadows", "motion-noise")]
    log = tmp_path / "drive.mcap"
    write_mcap(log, frames, fmt="jpeg")
    r = cli("tune-grass", log, "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["frames"] == 3 and r.json()["method"] == "auto"


@pytest.mark.parametrize("args, expect", [
    (["nothing-here.png"], "not found"),
    (["{imgs}", "--masks", "{tmp}/nomasks"], "folder not found"),
    (["{imgs}", "--range", "5:1"], "--range"),
    (["{imgs}", "--blur-px", "4"], "--blur-px"),
    (["{imgs}", "--tau", "nan"], "--tau"),
])
def test_tune_grass_bad_input(cli, shared_data, tmp_path, args, expect):
    imgs, _ = _frames_with_masks(shared_data, tmp_path, ["everything"])
    args = [a.format(imgs=imgs, tmp=tmp_path) for a in args]
    assert expect in _one_line_exit_2(cli("tune-grass", *args))


def test_tune_grass_missing_mask(cli, shared_data, tmp_path):
    imgs, masks = _frames_with_masks(shared_data, tmp_path, ["everything"])
    (masks / "everything.png").unlink()
    assert "no mask for everything.png" in _one_line_exit_2(cli("tune-grass", imgs, "--masks", masks))


# --- bench -----------------------------------------------------------------------
def test_bench_perception_json(cli):
    r = cli("bench", "perception", "--size", "320x180", "--frames", "20", "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["fps"] > 0 and j["size"] == [320, 180] and j["frames"] == 20
    assert {"blur_feature", "threshold", "morphology", "bev_warp", "scan"} == set(j["stage_ms"])
    assert "--size" in _one_line_exit_2(cli("bench", "perception", "--size", "640x480"))
    assert "--frames" in _one_line_exit_2(cli("bench", "perception", "--frames", "0"))


def test_help_has_examples(cli, capsys):
    for cmd in (["calibrate-bev"], ["perceive"], ["tune-grass"], ["bench", "perception"]):
        r = cli(*cmd, "--help")
        assert r.code == ExitStatus.OK and "Example" in capsys.readouterr().out, cmd


def test_calibrate_bev_with_a_lens_model(cli, tmp_path):
    """Raw (distorted) pixels of the 2024 ground points plus the lens model give back the shipped
    homography for the undistorted image, and the file carries the lens model."""
    from av4ev_cli.perception.calibration import BevCalibration, load_calibration

    cal = calibration()
    k = {"fx": 1442.19, "fy": 1440.91, "cx": 943.94, "cy": 542.58}
    d = [-0.1, 0.02, 0.0, 0.0]
    lens = BevCalibration.model_validate({**cal.model_dump(), "intrinsics": k, "distortion": d})
    gnd = np.array(cal.ground_points)
    raw, _ = lens.bev_to_image(cal.ground_to_bev(gnd))
    pts = " ".join(f"{u:.4f},{v:.4f}" for u, v in raw)
    out = tmp_path / "lens.yaml"
    r = cli("calibrate-bev", "--image-size", "1920x1080", "--image-points", pts, "--ground-points", GND_PTS,
            "--intrinsics", "1442.19,1440.91,943.94,542.58", "--distortion", "-0.1,0.02,0,0", "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    got = load_calibration(out)
    assert got.distortion == d and got.intrinsics is not None and got.intrinsics.fx == 1442.19
    probe = np.array([[960.0, 900.0, 1.0], [300.0, 650.0, 1.0]]).T
    a, b = got.H @ probe, cal.H @ probe
    assert np.abs(a[:2] / a[2] - b[:2] / b[2]).max() < 0.05
    r = cli("calibrate-bev", "--image-size", "1920x1080", "--image-points", pts, "--ground-points", GND_PTS,
            "--intrinsics", "1442.19,1440.91,943.94,542.58")
    assert "together" in _one_line_exit_2(r)


def test_tune_grass_thins_a_log(cli, shared_data, tmp_path):
    frames = [frame(shared_data, n)[0] for n in ("everything", "hard-shadows", "motion-noise", "dim-blue-cast")]
    log = tmp_path / "drive.mcap"
    write_mcap(log, frames, fmt="png")
    r = cli("tune-grass", log, "--every", "2", "--json")
    assert r.code == ExitStatus.OK and r.json()["frames"] == 2
    r = cli("tune-grass", log, "--max-frames", "3", "--json")
    assert r.code == ExitStatus.OK and r.json()["frames"] == 3
    assert "--every" in _one_line_exit_2(cli("tune-grass", log, "--every", "0"))
