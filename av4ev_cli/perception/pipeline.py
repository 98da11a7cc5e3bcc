"""One frame through the pipeline: crop -> blurred feature -> threshold -> open/close -> scan.

Everything that depends only on the calibration and the frame size is built once in
:class:`Perception`: the calibration scaled to the frame, the image rows the BEV needs up to the
maximum range (the rest of the frame, the sky and the far distance, is never looked at), the
scan's sample positions in the frame (each BEV sample taken back through the homography and the
lens model, so the scan reads the mask where the BEV warp would), and cv2.remap maps for the BEV
image itself, which only the overlay and the benchmark need.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import BevCalibration, layout_problem
from av4ev_cli.perception.grass import GrassMask
from av4ev_cli.perception.scan import RayCaster, ScanResult, ray_angles_rad

UNSEEN_VALUE = 128  # BEV cells the camera does not see, in the BEV mask image


@dataclass
class FrameResult:
    """What one frame gave: the grass mask of the cropped rows, the scan, stage times (ms)."""

    mask: np.ndarray  # uint8 0/255, rows row0.. of the frame
    row0: int
    scan: ScanResult
    stage_ms: dict[str, float] = field(default_factory=dict)


class Perception:
    """The pipeline for one calibration at one frame size (``width`` x ``height``)."""

    def __init__(self, cal: BevCalibration, width: int, height: int, step_px: float = 1.0,
                 tau: float | None = None) -> None:
        import cv2

        if width < 8 or height < 8:
            raise InputError(f"frame is {width}x{height}, expected at least 8x8 pixels", "frame")
        problem = layout_problem(cal.bev_size, cal.resolution_m_per_px, cal.max_range_m, step_px)
        if problem is not None:  # a model built without validation, or a finer step
            raise InputError(f"{problem[0]}: {problem[1]}", "calibration")
        cal = cal.scaled(width, height)
        if tau is not None:
            cal = cal.model_copy(update={"tau": float(tau)})
        self.cal = cal
        self.width, self.height = width, height
        self.grass = GrassMask(cal.tau, cal.blur_px, cal.open_px, cal.close_px, cal.feature)
        res = cal.resolution_m_per_px
        bw, bh = cal.bev_size

        # The BEV grid, back in the frame.
        uu, vv = np.meshgrid(np.arange(bw, dtype=np.float64), np.arange(bh, dtype=np.float64))
        img, front = cal.bev_to_image(np.stack([uu.ravel(), vv.ravel()], axis=1))
        ix, iy = img[:, 0].reshape(bh, bw), img[:, 1].reshape(bh, bw)
        seen = front.reshape(bh, bw) & self._inside(ix, iy)
        self.seen_bev = seen
        g = cal.bev_to_ground(np.stack([uu.ravel(), vv.ravel()], axis=1))
        dist = np.hypot(g[:, 0], g[:, 1]).reshape(bh, bw)
        need = seen & (dist <= cal.max_range_m + 2 * res)
        if not need.any():
            raise InputError("the camera sees no ground within the maximum range in the BEV; check the homography, "
                             "bev_size and max_range_m", "calibration")
        pad = self.grass.pad_px + 1
        self.row0 = max(0, int(np.floor(iy[need].min())) - pad)
        self.row1 = min(height, int(np.ceil(iy[need].max())) + 1 + pad)

        # Rays: samples every step_px BEV pixels from the reference pixel.
        angles = ray_angles_rad()
        step_m = res * step_px
        n_s = int(np.floor(cal.max_range_m / step_m)) + 1
        r = np.arange(n_s) * step_m
        gx = np.cos(angles)[:, None] * r[None, :]
        gy = np.sin(angles)[:, None] * r[None, :]
        buv = cal.ground_to_bev(np.stack([gx.ravel(), gy.ravel()], axis=1))
        in_bev = (buv[:, 0] >= -0.5) & (buv[:, 0] <= bw - 0.5) & (buv[:, 1] >= -0.5) & (buv[:, 1] <= bh - 0.5)
        simg, sfront = cal.bev_to_image(buv)
        col = np.rint(simg[:, 0])
        row = np.rint(simg[:, 1])
        sseen = in_bev & sfront & self._inside(simg[:, 0], simg[:, 1]) & (row >= self.row0) & (row < self.row1)
        col = np.where(sseen, col, 0).astype(np.int64)
        row = np.where(sseen, row - self.row0, 0).astype(np.int64)
        flat = (row * width + col).reshape(len(angles), n_s)
        sxy = np.stack([simg[:, 0], simg[:, 1] - self.row0], axis=1).reshape(len(angles), n_s, 2)
        self.caster = RayCaster(r, sseen.reshape(len(angles), n_s), flat, cal.max_range_m, angles, sxy)

        # cv2.remap maps of the BEV into the cropped rows (unseen cells read the border value),
        # for the BEV window that holds every cell seen within the range; the rest is unseen.
        vs, us = np.nonzero(need)
        self._win = (slice(int(vs.min()), int(vs.max()) + 1), slice(int(us.min()), int(us.max()) + 1))
        seen_w = need[self._win]
        mx = np.where(seen_w, ix[self._win], -10.0).astype(np.float32)
        my = np.where(seen_w, iy[self._win] - self.row0, -10.0).astype(np.float32)
        self._map1, self._map2 = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        self._mapf = (mx, my)

    def _inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x >= -0.5) & (x <= self.width - 0.5) & (y >= -0.5) & (y <= self.height - 0.5)

    def check_frame(self, frame: np.ndarray, where: str = "frame") -> None:
        """InputError unless ``frame`` is a BGR uint8 image of this pipeline's size."""
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise InputError(f"expected an 8-bit colour (BGR) image, got {frame.dtype} of shape {frame.shape}", where)
        if frame.shape[:2] != (self.height, self.width):
            raise InputError(f"frame is {frame.shape[1]}x{frame.shape[0]}, the pipeline was built for "
                             f"{self.width}x{self.height}", where)

    def crop(self, frame: np.ndarray) -> np.ndarray:
        return frame[self.row0:self.row1]

    def mask(self, frame: np.ndarray, tau: float | None = None) -> np.ndarray:
        """Grass mask of the rows the BEV needs (uint8, 255 = grass)."""
        return self.grass(self.crop(frame), tau)

    def scan_mask(self, mask: np.ndarray, value: np.ndarray | None = None, tau: float | None = None) -> ScanResult:
        """Scan a mask of the cropped rows; with the feature ``value`` the hits are refined."""
        t = self.grass.tau if tau is None else tau
        return self.caster(mask.reshape(-1), value, t)

    def __call__(self, frame: np.ndarray) -> ScanResult:
        """Scan one BGR frame."""
        value = self.grass.value(self.crop(frame))
        return self.scan_mask(self.grass.clean(self.grass.threshold(value)), value)

    def bev(self, crop_img: np.ndarray, interpolation: int | None = None, border: int = UNSEEN_VALUE) -> np.ndarray:
        """BEV image of the cropped rows (a mask or a colour crop); cells not seen within the
        maximum range are ``border``."""
        import cv2

        interp = cv2.INTER_NEAREST if interpolation is None else interpolation
        bw, bh = self.cal.bev_size
        out = np.full((bh, bw) + crop_img.shape[2:], border, dtype=crop_img.dtype)
        if interp == cv2.INTER_NEAREST:
            win = cv2.remap(crop_img, self._map1, self._map2, interp, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=border)
        else:
            win = cv2.remap(crop_img, self._mapf[0], self._mapf[1], interp, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=border)
        out[self._win] = win.reshape(out[self._win].shape)
        return out

    def run(self, frame: np.ndarray, with_bev: bool = False) -> tuple[FrameResult, np.ndarray | None]:
        """One frame with stage times in ms (``feature`` includes the blur); optionally the BEV mask."""
        t0 = time.perf_counter()
        crop = self.crop(frame)
        value = self.grass.value(crop)
        t1 = time.perf_counter()
        raw = self.grass.threshold(value)
        t2 = time.perf_counter()
        mask = self.grass.clean(raw)
        t3 = time.perf_counter()
        bev = self.bev(mask) if with_bev else None
        t4 = time.perf_counter()
        scan = self.scan_mask(mask, value)
        t5 = time.perf_counter()
        ms = {"blur_feature": (t1 - t0) * 1e3, "threshold": (t2 - t1) * 1e3, "morphology": (t3 - t2) * 1e3,
              "bev_warp": (t4 - t3) * 1e3, "scan": (t5 - t4) * 1e3}
        return FrameResult(mask, self.row0, scan, ms), bev

    def stats(self) -> dict:
        """Static figures: cropped rows, samples scanned per frame, rays that see ground."""
        return {"rows": [self.row0, self.row1], "samples": self.caster.n_samples,
                "rays_entering": int(self.caster.entered.sum())}
