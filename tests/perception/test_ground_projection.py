"""The one pixel -> ground projection, and its two users (the renderer and the simulated camera) agreeing."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import calibration

from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.ground_projection import FAR_M, front_sign, image_to_ground, pixel_ground
from av4ev_cli.perception.render import SKY_BGR, Scene, procedural_textures, render, truth_mask
from av4ev_cli.sim.sim_camera import SimCamera
from av4ev_cli.track import Track

SKY = np.array(SKY_BGR, dtype=np.uint8)
ALL_GRASS = Scene(half_width_m=-1.0)  # every ground point is grass: the truth mask is the ground mask


def _wide_straight(half_width_m: float = 120.0) -> Track:
    """A straight so wide that all ground within FAR_M of the kart lies on the simulator's raster."""
    x = np.arange(-20.0, 140.0, 1.0)
    return Track("wide", np.column_stack([x, np.zeros_like(x)]), np.full(len(x), half_width_m),
                 np.full(len(x), half_width_m), False)


def _horizon_at_the_bottom(width: int = 64, height: int = 48) -> BevCalibration:
    """A calibration whose horizon runs through the bottom row: w = (height - 1) - v, 0 at the bottom
    centre and > 0 above it (the sky half, which a fixed +1 sign would take for ground)."""
    return BevCalibration(name="horizon-at-the-bottom", image_size=(width, height), bev_size=(500, 700),
                          resolution_m_per_px=0.04, vehicle_px=(250.0, 699.0),
                          homography=((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, height - 1.0)))


def test_pixel_ground_is_the_calibration_homography_at_pixel_centres():
    cal = calibration()
    width, height = 320, 180
    pg = pixel_ground(cal, width, height)
    assert pg.is_ground.shape == (height, width) and pg.is_ground.any() and not pg.is_ground.all()
    scaled = cal.scaled(width, height)
    rows, cols = np.nonzero(pg.is_ground)
    pick = np.linspace(0, len(rows) - 1, 25).astype(int)
    for v, u in zip(rows[pick], cols[pick], strict=True):
        bev = scaled.H @ np.array([u, v, 1.0])
        want = scaled.bev_to_ground(bev[:2] / bev[2])[0]  # image -> BEV -> ground by the calibration's own maps
        assert (pg.x_m[v, u], pg.y_m[v, u]) == pytest.approx(tuple(want), abs=1e-9)
    assert (pg.x_m[pg.is_ground] > 0).all() and (np.hypot(pg.x_m, pg.y_m)[pg.is_ground] < FAR_M).all()
    assert (pg.x_m[~pg.is_ground] == 0).all() and (pg.y_m[~pg.is_ground] == 0).all()
    assert pg.is_ground[-1, width // 2] and not pg.is_ground[0].any()  # the ground is below the horizon
    assert front_sign(scaled, image_to_ground(scaled)) == np.sign((scaled.H @ [(width - 1) / 2, height - 1, 1])[2])


def test_the_renderer_and_the_simulated_camera_see_ground_at_the_same_pixels():
    cal = calibration()
    width, height = 320, 180
    ground = pixel_ground(cal, width, height).is_ground
    assert (truth_mask(cal, width, height, ALL_GRASS) > 0).tolist() == ground.tolist()
    grass, asphalt = procedural_textures(0, 64)
    frame, truth = render(cal, width, height, grass, asphalt, ALL_GRASS, supersample=1)
    assert (truth > 0).tolist() == ground.tolist()
    cam = SimCamera(cal, _wide_straight(), width, height, noise_sigma=0.0)
    sim_frame = cam.frame(10.0, 0.0, 0.0)
    sim_sky = (sim_frame == SKY).all(axis=2)
    assert sim_sky.tolist() == (~ground).tolist()
    ox, oy = cal.reference_offset_m  # the simulator keeps the projection's points, moved to the rear axle
    pg = pixel_ground(cal, width, height)
    assert np.allclose(cam.gxy[..., 0][ground[cam.row0:]], (pg.x_m + ox)[cam.row0:][ground[cam.row0:]], atol=1e-4)
    assert np.allclose(cam.gxy[..., 1][ground[cam.row0:]], (pg.y_m + oy)[cam.row0:][ground[cam.row0:]], atol=1e-4)


def test_a_horizon_through_the_bottom_centre_is_no_ground_for_either_user():
    cal = _horizon_at_the_bottom()
    assert (cal.H @ np.array([31.5, 47.0, 1.0]))[2] == 0.0
    assert front_sign(cal, image_to_ground(cal)) == 0.0
    pg = pixel_ground(cal, 64, 48)
    assert not pg.is_ground.any() and not pg.x_m.any() and not pg.y_m.any()
    grass, asphalt = procedural_textures(0, 64)
    _, truth = render(cal, 64, 48, grass, asphalt, ALL_GRASS, supersample=1)
    assert not truth.any()
    for noise_sigma in (0.0, 3.0):
        cam = SimCamera(cal, _wide_straight(), 64, 48, noise_sigma=noise_sigma)
        assert cam.row0 == 48 and (cam.frame(10.0, 0.0, 0.0) == SKY).all()  # all sky, no crash


def test_the_front_sign_falls_back_to_the_bev_homography_when_the_ground_map_has_w_zero():
    cal = calibration()
    bottom_centre = np.array([(cal.image_size[0] - 1) / 2.0, cal.image_size[1] - 1.0, 1.0])
    w_bev = (cal.H @ bottom_centre)[2]
    assert w_bev != 0
    g = image_to_ground(cal).copy()
    assert front_sign(cal, g) == np.sign((g @ bottom_centre)[2]) == np.sign(w_bev)
    g[2] = 0.0  # the image -> ground map lost its w at the pixel: the calibration's own image -> BEV w decides
    assert front_sign(cal, g) == np.sign(w_bev)
    g[2] = -image_to_ground(cal)[2]  # a sign of its own wins over the BEV's
    assert front_sign(cal, g) == -np.sign(w_bev)
