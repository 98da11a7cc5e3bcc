"""The simulated camera: what the calibrated camera would see of the track, grass outside the edges.

Every pixel of the frame is taken to the ground once, by the projection the renderer uses too
(:func:`av4ev_cli.perception.ground_projection.pixel_ground`), into the vehicle frame (the
calibration's ``reference_offset_m`` from the rear axle). The track is drawn once into a world
raster (asphalt inside the edges, grass outside, with the procedural textures of
:mod:`av4ev_cli.perception.render`), and each frame is one ``cv2.remap`` of that raster at the
kart's pose (nearest neighbour: the raster is finer than the far pixels, and the perception blur
smooths the rest), plus sensor noise. Pixels above the horizon or beyond ``FAR_M`` are sky.
"""

from __future__ import annotations

import math

import numpy as np

from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.ground_projection import pixel_ground
from av4ev_cli.perception.render import SKY_BGR, procedural_textures
from av4ev_cli.track import Track

RASTER_M = 0.05  # world raster resolution, m/px
MARGIN_M = 30.0  # raster margin around the track edges


def track_raster(track: Track, seed: int = 0, res_m: float = RASTER_M) -> tuple[np.ndarray, tuple[float, float]]:
    """(BGR world image, (x0, y_top)): pixel (c, r) is at x = x0 + c res, y = y_top - r res."""
    import cv2

    left, right = track.edges()
    pts = np.vstack([left, right])
    x0, y0 = pts.min(axis=0) - MARGIN_M
    x1, y1 = pts.max(axis=0) + MARGIN_M
    w, h = int(math.ceil((x1 - x0) / res_m)), int(math.ceil((y1 - y0) / res_m))

    def px(poly: np.ndarray) -> np.ndarray:
        return np.round(np.column_stack([(poly[:, 0] - x0) / res_m, (y1 - poly[:, 1]) / res_m]) * 16).astype(np.int32)

    a = np.zeros((h, w), np.uint8)
    b = np.zeros((h, w), np.uint8)
    if track.closed:
        cv2.fillPoly(a, [px(left)], 255, cv2.LINE_8, 4)
        cv2.fillPoly(b, [px(right)], 255, cv2.LINE_8, 4)
        asphalt_alpha = cv2.absdiff(a, b)
    else:
        cv2.fillPoly(a, [px(np.vstack([left, right[::-1]]))], 255, cv2.LINE_8, 4)
        asphalt_alpha = a
    grass_t, asphalt_t = procedural_textures(seed, 256)
    # textures: 2 m per grass tile, 4 m per asphalt tile, as render.Scene's defaults
    gt = cv2.resize(grass_t, (int(2.0 / res_m), int(2.0 / res_m)), interpolation=cv2.INTER_AREA)
    at = cv2.resize(asphalt_t, (int(4.0 / res_m), int(4.0 / res_m)), interpolation=cv2.INTER_AREA)
    g = np.tile(gt, (h // gt.shape[0] + 1, w // gt.shape[1] + 1, 1))[:h, :w]
    s = np.tile(at, (h // at.shape[0] + 1, w // at.shape[1] + 1, 1))[:h, :w]
    img = g.copy()
    cv2.copyTo(s, asphalt_alpha, img)
    return img, (float(x0), float(y1))


class SimCamera:
    """Renders ``width`` x ``height`` BGR frames at a pose; call :meth:`frame` (deterministic per seed)."""

    def __init__(self, cal: BevCalibration, track: Track, width: int, height: int, noise_sigma: float = 3.0,
                 seed: int = 0) -> None:
        gx, gy, ground = pixel_ground(cal, width, height)
        ox, oy = cal.reference_offset_m
        rows = np.flatnonzero(ground.any(axis=1))
        self.row0 = int(rows[0]) if len(rows) else height
        far = np.float32(1e6)  # not ground: maps far off the raster, drawn as the border (sky)
        gxy = np.stack([np.where(ground, gx + ox, far), np.where(ground, gy + oy, far)], axis=2)
        self.gxy = gxy[self.row0:].astype(np.float32)  # vehicle frame from the rear axle, ground rows only
        self.world, (self.x0, self.y_top) = track_raster(track, seed)
        self.width, self.height = width, height
        self.noise_sigma = noise_sigma
        self.rng = np.random.default_rng(seed + 7)
        self._sky = tuple(float(v) for v in SKY_BGR)
        self._buf = np.empty((height, width, 3), np.uint8)
        self._buf[:] = np.array(SKY_BGR, dtype=np.uint8)
        # a bank of noise frames drawn once (positive and negative parts, saturating adds)
        self._noise = None
        if noise_sigma > 0:
            n = np.rint(self.rng.normal(0.0, noise_sigma, (6, height - self.row0, width, 3)))
            self._noise = [(np.clip(a, 0, 255).astype(np.uint8), np.clip(-a, 0, 255).astype(np.uint8)) for a in n]

    def frame(self, x_m: float, y_m: float, yaw_rad: float) -> np.ndarray:
        """The frame seen from the rear-axle pose (x, y, yaw); all sky when no pixel sees the ground."""
        import cv2

        if self.row0 >= self.height:
            return self._buf.copy()
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        k = 1.0 / RASTER_M
        # vehicle (gx, gy) -> world raster (col, row): one affine map for both
        m = np.array([[c * k, -s * k, (x_m - self.x0) * k], [-s * k, -c * k, (self.y_top - y_m) * k]])
        maps = cv2.transform(self.gxy, m)
        img = np.empty_like(self._buf)
        img[: self.row0] = self._buf[: self.row0]  # the sky rows
        g = img[self.row0:]
        cv2.remap(self.world, maps, None, cv2.INTER_NEAREST, dst=g, borderMode=cv2.BORDER_CONSTANT,
                  borderValue=self._sky)
        if self._noise is not None:  # the sky rows stay clean (nothing looks at them)
            pos, neg = self._noise[int(self.rng.integers(len(self._noise)))]
            cv2.add(g, pos, dst=g)
            cv2.subtract(g, neg, dst=g)
        return img
