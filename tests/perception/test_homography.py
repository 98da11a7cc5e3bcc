"""Fitting the homography: exact 4-point fit, robust fit, degenerate input, the checkerboard."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import calibration, textures
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.errors import InputError
from av4ev_cli.perception.homography import board_points, fit_homography
from av4ev_cli.perception.render import Scene, render

IMG = np.array([(58, 702), (712, 493), (1092, 493), (1666, 702)], float)
GND = np.array([(3.048, 2.6), (12.192, 2.6), (12.192, -2.4), (3.048, -2.4)])
SIZE = (1920, 1080)
BEV = ((250.0, 699.0), 0.04)


def _fit(img, gnd, size=SIZE):
    return fit_homography(img, gnd, size, *BEV)


def _img_of(gnd: np.ndarray) -> np.ndarray:
    """Exact image pixels of ground points through the shipped calibration."""
    cal = calibration()
    return cal.bev_to_image(cal.ground_to_bev(gnd))[0]


def test_four_points_fit_exactly_and_match_the_shipped_file():
    f = _fit(IMG, GND)
    assert f.method == "exact" and f.rms_px < 1e-3 and f.rms_m < 1e-4
    assert np.allclose(f.homography, calibration().H, rtol=1e-6, atol=1e-9)


def test_more_points_use_a_robust_fit_that_ignores_an_outlier():
    rng = np.random.default_rng(0)
    gnd = np.stack([rng.uniform(2.0, 15.0, 30), rng.uniform(-3.0, 3.0, 30)], axis=1)
    img = _img_of(gnd) + rng.normal(0, 0.3, (30, 2))
    img[5] += (60.0, -40.0)  # one badly clicked point
    f = _fit(img, gnd)
    assert f.method == "ransac" and not f.inliers[5] and f.inliers.sum() >= 27
    ref = calibration().H
    probe = np.array([[960.0, 800.0, 1.0], [400.0, 600.0, 1.0]]).T
    a, b = f.homography @ probe, ref @ probe
    assert np.abs(a[:2] / a[2] - b[:2] / b[2]).max() < 1.0  # BEV px


@pytest.mark.parametrize("img, gnd, where, msg", [
    (IMG[:3], GND[:3], "image_points", "at least 4"),
    (IMG, GND[:3], "ground_points", "pairs"),
    (np.array([(58, 702), (58, 702), (1092, 493), (1666, 702)], float), GND, "image_points", "are the same"),
    (IMG, np.array([(3.0, 2.6), (6.0, 2.6), (9.0, 2.6), (3.0, -2.4)]), "ground_points", "one line"),
    (np.array([(100, 900), (500, 800), (900, 700), (1666, 702)], float), GND, "image_points", "one line"),
    (IMG, GND[[0, 1, 3, 2]], "image_points", "horizon"),
    (IMG, np.array([(3.0, 2.6), (12.0, 2.6), (12.0, -2.4), (-1.0, -2.4)]), "ground_points", "ahead"),
])
def test_degenerate_input_is_refused(img, gnd, where, msg):
    with pytest.raises(InputError) as exc:
        _fit(img, gnd)
    assert exc.value.where == where and msg in exc.value.detail


def test_an_image_size_that_contradicts_the_points():
    with pytest.raises(InputError, match="outside the 1280x720 image"):
        _fit(IMG, GND, (1280, 720))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(2.0, 14.0), st.floats(-3.0, 3.0)), min_size=4, max_size=4, unique=True))
def test_any_good_four_points_reproduce_the_ground(pts):
    """Four spread ground points seen through the shipped camera give back its homography."""
    gnd = np.array(pts)
    c = gnd - gnd.mean(axis=0)
    area = np.linalg.svd(c, compute_uv=False)
    if area[1] < 0.5 or np.min(np.linalg.norm(gnd[:, None] - gnd[None], axis=2) + np.eye(4) * 9) < 0.5:
        return  # too close to degenerate for a meaningful comparison
    img = _img_of(gnd)
    if not ((img >= 0).all() and (img[:, 0] < 1920).all() and (img[:, 1] < 1080).all()):
        return  # outside the frame: the camera cannot see them
    try:
        f = _fit(img, gnd)
    except InputError as exc:  # three nearly in a line: refused, fine
        assert "one line" in exc.detail
        return
    probe = np.array([[960.0, 900.0, 1.0]]).T
    a, b = f.homography @ probe, calibration().H @ probe
    assert np.abs(a[:2] / a[2] - b[:2] / b[2]).max() < 0.5


@pytest.mark.parametrize("yaw", [0.0, 12.0])
def test_checkerboard_on_the_ground(shared_data, yaw):
    cal = calibration().scaled(1280, 720)
    grass, asphalt = textures(shared_data)
    board = (7, 5, 0.15, 2.6, 0.45, yaw)
    frame, _ = render(cal, 1280, 720, grass, asphalt, Scene(seed=3, board=board), supersample=2)
    img, gnd = board_points(frame, 7, 5, 0.15, 2.6, 0.45, yaw)
    assert len(img) == 35
    # Detected corners sit where the true camera puts those ground points.
    true_img = cal.bev_to_image(cal.ground_to_bev(gnd))[0]
    assert np.abs(img - true_img).max() < 2.0  # far corners of a turned board are a few px tall
    f = fit_homography(img, gnd, (1280, 720), *BEV)
    assert f.rms_px < 0.5 and f.rms_m < 0.005
    # Near the board the fitted BEV agrees with the true one within a pixel.
    near = cal.bev_to_image(cal.ground_to_bev(np.array([[3.0, 0.0], [3.5, -0.5]])))[0]
    p = np.concatenate([near, np.ones((2, 1))], axis=1).T
    a, b = f.homography @ p, cal.H @ p
    assert np.abs(a[:2] / a[2] - b[:2] / b[2]).max() < 1.0


def test_no_board_found(shared_data):
    grass, asphalt = textures(shared_data)
    frame, _ = render(calibration(), 960, 540, grass, asphalt, Scene(seed=3), supersample=1)
    with pytest.raises(InputError, match="no 7x5 checkerboard") as exc:
        board_points(frame, 7, 5, 0.1, 3.0, 0.0)
    assert exc.value.where == "image"
