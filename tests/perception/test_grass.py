"""The grass mask on hard rendered frames (lighting, brown grass, kerbs, lines, blur, noise)."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import HARD, calibration, frame
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.perception import tune
from av4ev_cli.perception.grass import GrassMask
from av4ev_cli.perception.pipeline import Perception


def _iou(pred: np.ndarray, gt: np.ndarray) -> float:
    return float((pred & gt).sum() / max(1, (pred | gt).sum()))


@pytest.mark.parametrize("name", sorted(HARD))
def test_shipped_tau_on_each_hard_scene(shared_data, name):
    f, truth = frame(shared_data, name)
    pipe = Perception(calibration(), 640, 360)
    pred = pipe.mask(f) > 0
    assert _iou(pred, truth[pipe.row0:pipe.row1] > 0) >= 0.95, name


def test_hard_scenes_are_hard(shared_data):
    """A tau that would do for green grass on grey asphalt fails on the hard set: it proves something."""
    frames = [frame(shared_data, n) for n in HARD]
    pipe = Perception(calibration(), 640, 360)
    rows = tune.sweep([pipe] * len(frames), [f for f, _ in frames], [t for _, t in frames], np.array([-7.0, 25.0]))
    assert rows[0].iou >= 0.97 and rows[1].iou < 0.93


def test_paper_feature_beats_the_2024_abs_bg_rule(shared_data):
    """|b - g| > 28 (the original code) does worse than 0.6 g - b on the hard scenes, even tuned."""
    frames = [frame(shared_data, n) for n in HARD]
    fs, ts = [f for f, _ in frames], [t for _, t in frames]
    paper = Perception(calibration(), 640, 360)
    absbg = Perception(calibration().model_copy(update={"feature": "abs-bg"}), 640, 360)
    best_paper = tune.best(tune.sweep([paper] * 8, fs, ts, np.arange(-20.0, 21.0, 1.0)))
    best_abs = tune.best(tune.sweep([absbg] * 8, fs, ts, np.arange(10.0, 61.0, 1.0)))
    at_28 = tune.sweep([absbg] * 8, fs, ts, np.array([28.0]))[0]
    assert best_paper.iou > best_abs.iou > 0.9 and best_paper.iou > at_28.iou


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255), st.floats(-100, 100))
def test_unblurred_mask_is_the_paper_formula(b, g, r, tau):
    img = np.zeros((9, 9, 3), np.uint8)
    img[...] = (b, g, r)
    m = GrassMask(tau, 1, 1, 1)(img)
    f32 = np.float32(0.6) * np.float32(g) - np.float32(b)
    assert bool(m[4, 4]) == bool(f32 >= np.float32(tau))


def test_blurring_the_feature_equals_blurring_the_image():
    import cv2

    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    gm = GrassMask(0.0, 7, 1, 1)
    blurred = cv2.GaussianBlur(img.astype(np.float32), (7, 7), 0)
    ref = 0.6 * blurred[..., 1] - blurred[..., 0]
    assert np.abs(gm.value(img) - ref).max() < 1e-3


def test_open_then_close_removes_specks_and_fills_holes():
    m = np.zeros((40, 40), np.uint8)
    m[:, 20:] = 255
    m[5, 5] = 255  # a speck on the track
    m[30, 30] = 0  # a hole in the grass
    gm = GrassMask(0.0, 1, 3, 3)
    out = gm.clean(m)
    assert out[5, 5] == 0 and out[30, 30] == 255 and out[20, 25] == 255 and out[20, 10] == 0


def test_bad_parameters():
    with pytest.raises(InputError, match="odd"):
        GrassMask(0.0, 4)
    with pytest.raises(InputError, match="finite"):
        GrassMask(float("nan"))


def test_one_odd_kernel_check_for_the_mask_the_calibration_and_tune_grass(cli):
    """grass.odd_px is the one check: GrassMask (any odd size, a scaled-up calibration may exceed 99)
    and tune-grass's --blur-px/--open-px/--close-px (at most MAX_KERNEL_PX, as a calibration file holds)."""
    from av4ev_cli.cli import tune_cmd
    from av4ev_cli.perception import grass
    from av4ev_cli.perception.calibration import BevCalibration

    assert not hasattr(tune_cmd, "_odd") and not hasattr(grass, "_odd")
    assert BevCalibration.model_fields["blur_px"].metadata[-1].le == grass.MAX_KERNEL_PX
    assert GrassMask(0.0, 101).blur_px == 101 and grass.odd_px(99, "k", grass.MAX_KERNEL_PX) == 99
    for k in (0, -3, 4):
        with pytest.raises(InputError, match=f"must be an odd number of pixels >= 1, got {k}"):
            GrassMask(0.0, open_px=k)
    for flag in ("--blur-px", "--open-px", "--close-px"):
        for k in (0, 4, 101):
            with pytest.raises(InputError) as e:
                grass.odd_px(k, flag, grass.MAX_KERNEL_PX)
            r = cli("tune-grass", "nothing.png", flag, k)
            lines = [ln for ln in r.err.splitlines() if ln.strip()]
            assert r.code == ExitStatus.USAGE and lines == [f"error: {e.value}"], r.err
            assert str(e.value) == f"{flag}: must be an odd number of pixels from 1 to 99, got {k}"
