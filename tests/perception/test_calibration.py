"""The shipped BEV calibration, its pixel conventions, and scaling to a lower camera resolution."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import CAL_FILE, calibration
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.config import read_yaml
from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import BevCalibration, load_calibration
from av4ev_cli.perception.pipeline import Perception

PAIRS_IMG = np.array([(58, 702), (712, 493), (1092, 493), (1666, 702)], float)
PAIRS_GND = np.array([(3.048, 2.6), (12.192, 2.6), (12.192, -2.4), (3.048, -2.4)])


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    p = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ h.T
    return p[:, :2] / p[:, 2:3]


def test_shipped_file_is_the_2024_calibration():
    cal = calibration()
    assert cal.image_size == (1920, 1080) and cal.bev_size == (500, 700)
    assert cal.resolution_m_per_px == 0.04 and cal.vehicle_px == (250.0, 699.0)
    assert cal.image_points is not None and cal.ground_points is not None
    assert np.allclose(cal.image_points, PAIRS_IMG) and np.allclose(cal.ground_points, PAIRS_GND)
    # The homography takes every 2024 image point to its ground point (through the BEV convention).
    g = cal.bev_to_ground(_apply(cal.H, PAIRS_IMG))
    assert np.abs(g - PAIRS_GND).max() < 1e-5  # getPerspectiveTransform works in float32
    # u = u0 - y / res, v = v0 - x / res
    assert np.allclose(cal.ground_to_bev(np.array([[3.048, 2.6]])), [[250 - 65.0, 699 - 76.2]])
    assert cal.reference_offset_m == (0.2, 0.0)
    text = CAL_FILE.read_text()
    assert "u = u0 - y / resolution_m_per_px" in text and "v = v0 - x / resolution_m_per_px" in text


def test_nearest_seen_ground_and_horizon():
    cal = calibration()
    bottom = cal.bev_to_ground(_apply(cal.H, np.array([[959.5, 1079.0]])))[0]
    assert 1.3 < bottom[0] < 1.5  # "about 1.4 m ahead"
    hv = cal.horizon_v()
    assert hv is not None and 400 < hv < 460
    pipe = Perception(cal, 1920, 1080)
    assert pipe.row0 > hv  # the sky is never processed


def test_bev_to_image_inverts_the_homography():
    cal = calibration()
    uv = np.array([[250.0, 600.0], [100.0, 300.0], [400.0, 650.0]])
    img, front = cal.bev_to_image(uv)
    assert front.all()
    assert np.abs(_apply(cal.H, img) - uv).max() < 1e-6
    # A BEV cell behind the camera's horizon is not "in front".
    far = cal.ground_to_bev(np.array([[-5.0, 0.0]]))
    assert not cal.bev_to_image(far)[1][0]


@settings(max_examples=40, deadline=None)
@given(st.floats(100, 1800), st.floats(500, 1070), st.sampled_from([(640, 360), (1280, 720), (960, 540)]))
def test_scaled_calibration_sees_the_same_ground(u, v, size):
    """A pixel of the full frame and the same spot of a resized frame map to one BEV pixel."""
    cal = calibration()
    w, h = size
    s = w / 1920
    small = cal.scaled(w, h)
    full_bev = _apply(cal.H, np.array([[u, v]]))
    small_bev = _apply(small.H, np.array([[(u + 0.5) * s - 0.5, (v + 0.5) * s - 0.5]]))
    assert np.abs(full_bev - small_bev).max() < 1e-6
    assert small.blur_px % 2 == 1 and small.close_px <= cal.close_px


def test_scaled_refuses_another_aspect_ratio():
    with pytest.raises(InputError, match="aspect ratio"):
        calibration().scaled(640, 480)


@pytest.mark.parametrize("key, value, msg", [
    ("tau", float("nan"), "finite"),
    ("resolution_m_per_px", 0.0, "> 0"),
    ("blur_px", 4, "odd"),
    ("homography", [[0, 0, 0], [0, 0, 0], [0, 0, 1]], "singular"),
    ("bev_size", [500], "bev_size[1]: required"),
    ("colour", "green", "unknown field"),
])
def test_bad_calibration_files_are_one_line_errors(tmp_path, key, value, msg):
    data = read_yaml(CAL_FILE)
    data[key] = value
    p = tmp_path / "bad.yaml"
    import yaml

    p.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError) as exc:
        load_calibration(p)
    assert msg in str(exc.value) and "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_lens_model_is_applied_when_given():
    """With intrinsics and distortion, BEV cells are looked up in the raw (distorted) frame."""
    cal = calibration()
    k = dict(fx=1442.19, fy=1440.91, cx=943.94, cy=542.58)
    lens = BevCalibration.model_validate({**cal.model_dump(), "intrinsics": k, "distortion": [-0.1, 0.02, 0, 0]})
    uv = np.array([[250.0, 600.0], [120.0, 400.0]])
    undist, _ = cal.bev_to_image(uv)
    raw, front = lens.bev_to_image(uv)
    assert front.all()
    import cv2

    # Undistorting the raw pixels gives back the pixels the homography was fitted in.
    kk = lens.camera_matrix()
    assert kk is not None
    back = cv2.undistortPoints(raw.reshape(-1, 1, 2), kk, np.array([-0.1, 0.02, 0, 0]), P=kk).reshape(-1, 2)
    assert np.abs(back - undist).max() < 0.05
    assert np.abs(raw - undist).max() > 1.0  # and the model did move them
    with pytest.raises(ValueError):
        BevCalibration.model_validate({**cal.model_dump(), "intrinsics": k})
