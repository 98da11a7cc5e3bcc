"""tune-grass's core (perception/tune_run.py): frames and masks, the choice of tau, the calibration it writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _scenes import CAL_FILE, calibration, frame

from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.perception.tune_run import (
    CameraLock,
    TuneFrames,
    choose_tau,
    pipelines,
    read_tune_frames,
    sheet_png,
    store_tau,
    taus_around,
)


def _png(path: Path, img: np.ndarray) -> Path:
    import cv2

    path.write_bytes(cv2.imencode(".png", img)[1].tobytes())
    return path


@pytest.fixture
def frames_and_masks(shared_data, tmp_path):
    imgs, masks = tmp_path / "frames", tmp_path / "masks"
    imgs.mkdir()
    masks.mkdir()
    for n in ("brown-patches", "everything", "hard-shadows"):
        f, m = frame(shared_data, n, 320, 180, supersample=1)
        _png(imgs / f"{n}.png", f)
        _png(masks / f"{n}.png", m)
    return imgs, masks


def test_every_nth_frame_up_to_the_most_with_its_mask(frames_and_masks):
    imgs, masks = frames_and_masks
    got = read_tune_frames([str(imgs)], None, every=2, max_frames=40, masks=masks)
    assert [Path(n).name for n in got.names] == ["brown-patches.png", "hard-shadows.png"]  # sorted, every 2nd
    assert len(got.truths) == 2 and got.truths[0].dtype == np.uint8 and got.truths[0].shape == (180, 320)
    one = read_tune_frames([str(imgs)], None, every=1, max_frames=1, masks=None)
    assert len(one.images) == 1 and one.truths == []
    (masks / "everything.png").unlink()
    with pytest.raises(InputError, match="no mask for everything.png") as exc:
        read_tune_frames([str(imgs)], None, every=1, max_frames=40, masks=masks)
    assert exc.value.where == "--masks"


def test_a_frame_of_another_aspect_is_refused_under_its_name():
    cal = calibration()
    ok = TuneFrames([np.zeros((180, 320, 3), np.uint8)] * 2, ["a.png", "b.png"])
    pipes = pipelines(cal, ok)
    assert pipes[0] is pipes[1]  # one pipeline per frame size
    with pytest.raises(InputError) as exc:
        pipelines(cal, TuneFrames([np.zeros((100, 100, 3), np.uint8)], ["square.png"]))
    assert exc.value.where == "square.png" and "aspect ratio" in exc.value.detail


def test_tau_from_masks_pinned_and_by_otsu(frames_and_masks):
    imgs, masks = frames_and_masks
    cal = calibration()
    tf = read_tune_frames([str(imgs)], None, 1, 40, masks)
    pipes = pipelines(cal, tf)
    swept = choose_tau(cal, pipes, tf, None, np.arange(-20.0, 21.0, 5.0), with_masks=True)
    assert swept["method"] == "masks" and swept["frames"] == 3 and len(swept["table"]) == 9
    assert swept["mean_iou"] == pytest.approx(max(r["iou"] for r in swept["table"]), abs=1e-5)
    assert swept["tau"] in [r["tau"] for r in swept["table"]] and swept["mean_iou"] > 0.9
    assert list(swept)[:2] == ["frames", "calibration"] and list(swept)[-4:] == ["feature", "blur_px", "open_px",
                                                                                 "close_px"]
    pinned = choose_tau(cal, pipes, tf, 3.0, np.arange(-20.0, 21.0, 5.0), with_masks=True)
    assert pinned["method"] == "pinned" and pinned["tau"] == 3.0 and len(pinned["table"]) == 1
    auto = choose_tau(cal, pipes, tf, None, np.array([0.0]), with_masks=False)
    assert auto["method"] == "auto" and auto["mean_iou"] is None and "precision" not in auto
    assert [r["tau"] for r in auto["table"]] == [round(t, 3) for t in taus_around(auto["tau"])]
    png = sheet_png(tf, pipes, auto["tau"])
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def test_the_camera_lock_turns_auto_off_only_for_what_is_given():
    cal = calibration()
    c = CameraLock(exposure_us=8000.0).controls(cal)
    assert c["exposure_us"] == 8000.0 and c["auto_exposure"] is False
    assert c["white_balance_k"] == cal.camera_controls.white_balance_k
    assert c["auto_white_balance"] == cal.camera_controls.auto_white_balance
    c = CameraLock(iso=200.0, white_balance_k=5500.0).controls(cal)
    assert (c["iso"], c["white_balance_k"], c["auto_white_balance"]) == (200.0, 5500.0, False)
    assert c["auto_exposure"] == cal.camera_controls.auto_exposure


def test_tau_goes_into_a_new_copy_or_updates_the_file_in_place(tmp_path):
    cal = calibration().model_copy(update={"blur_px": 7})
    new = tmp_path / "mine.yaml"
    store_tau(new, cal, 12.5, CameraLock(exposure_us=8000.0), update=False)
    got = load_calibration(new)
    assert got.name == "mine" and got.tau == 12.5 and got.blur_px == 7 and got.camera_controls.exposure_us == 8000.0
    kept = tmp_path / "kept.yaml"
    kept.write_text(CAL_FILE.read_text())
    store_tau(kept, calibration(), -3.0, CameraLock(), update=True)
    text = kept.read_text()
    assert "tau: -3.0" in text and "# AV4EV BEV calibration" in text  # the comments are kept
    assert load_calibration(kept).H.tolist() == calibration().H.tolist()
    broken = tmp_path / "broken.yaml"
    broken.write_text("- a list\n")
    with pytest.raises(InputError, match="top level must be a mapping"):
        store_tau(broken, calibration(), 1.0, CameraLock(), update=True)
