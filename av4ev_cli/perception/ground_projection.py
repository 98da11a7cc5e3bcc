"""The one projection from image pixels to the ground, for the renderer and the simulated camera.

Ground points are metres in the vehicle frame from the calibration's reference point (x forward,
y left, ROS REP 103). The image -> ground map is the calibration's homography (image px -> BEV px)
followed by the inverse of the affine ground -> BEV map (:func:`ground_to_bev_matrix`); no lens
model (the pixels are those of the undistorted image).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from av4ev_cli.perception.calibration import BevCalibration, ground_to_bev_matrix

FAR_M = 80.0  # ground farther than this from the reference point counts as sky (haze)
FRONT_EPS = 1e-9  # |w| below this is at the horizon: not ground


class PixelGround(NamedTuple):
    """Where every pixel centre of a frame meets the ground; arrays of shape (height, width).

    ``x_m``, ``y_m``: ground metres (x forward, y left) where ``is_ground``, 0 elsewhere.
    ``is_ground``: the pixel sees the ground in front of the camera (not above the horizon), ahead of
    the reference point (x > 0) and nearer than ``far_m``.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    is_ground: np.ndarray


def image_to_ground(cal: BevCalibration) -> np.ndarray:
    """3x3 homography image px -> ground metres (x forward, y left) of a calibration without a lens model."""
    a = ground_to_bev_matrix(cal.vehicle_px, cal.resolution_m_per_px)
    return np.linalg.inv(a) @ cal.H


def front_sign(cal: BevCalibration, image_to_ground_h: np.ndarray) -> float:
    """+1 or -1: the sign of the homogeneous w that pixels seeing the ground have; 0 when none is known.

    A homography is fixed only up to a scale, and so up to its sign: ``w`` > 0 is not "in front"
    by itself. The pixels below the horizon share one sign of ``w`` and those above it the other,
    so the sign is read off a pixel that sees the ground: the bottom centre of the frame (the one
    ``calibrate-bev`` checks lies on the ground side of the horizon). That pixel's ``w`` in the
    image -> ground map decides. When it is exactly 0 (the horizon passes through the pixel,
    or the inversion lost it) the calibration's own image -> BEV ``w`` at the pixel decides (the
    ground -> BEV map is affine, so it has the same sign). When that is 0 too, no side of the
    horizon is known to be ground and the result is 0: nothing is ground. A fixed +1 in that
    case (the old rule of the simulated camera) is a guess, and a wrong guess draws the sky half
    of the plane (the ground behind the camera, mirrored) as ground.
    """
    w_px, h_px = cal.image_size
    bottom_centre = np.array([(w_px - 1) / 2.0, h_px - 1.0, 1.0])
    w_ground = float((image_to_ground_h @ bottom_centre)[2])
    if w_ground != 0:
        return float(np.sign(w_ground))
    return float(np.sign((cal.H @ bottom_centre)[2]))


def pixel_ground(cal: BevCalibration, width: int, height: int, far_m: float = FAR_M) -> PixelGround:
    """The ground under every pixel centre of a ``width`` x ``height`` frame (the calibration scaled to it).

    Vectorised: one pass of numpy over the frame. The side of the horizon that is ground is
    :func:`front_sign`'s.
    """
    scaled = cal.scaled(width, height)
    g = image_to_ground(scaled)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    p0 = g[0, 0] * u + g[0, 1] * v + g[0, 2]
    p1 = g[1, 0] * u + g[1, 1] * v + g[1, 2]
    w = g[2, 0] * u + g[2, 1] * v + g[2, 2]
    sign = front_sign(scaled, g)
    front = w * sign > FRONT_EPS
    w_front = np.where(front, w, 1.0)
    x, y = p0 / w_front, p1 / w_front
    is_ground = front & (x > 0) & (np.hypot(x, y) < far_m)
    return PixelGround(np.where(is_ground, x, 0.0), np.where(is_ground, y, 0.0), is_ground)
