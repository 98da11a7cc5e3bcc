"""The BEV calibration file (``calibrations/NAME.yaml``) and its geometry.

Conventions (docs/perception.md):

* ``homography`` maps an image pixel (u, v, 1) -- of the undistorted image when the file has
  ``intrinsics`` and ``distortion`` -- to a BEV pixel, at ``image_size``.
* A ground point (x forward, y left, metres from the calibration's reference point) has the
  BEV pixel ``u = u0 - y / res``, ``v = v0 - x / res``, with ``(u0, v0) = vehicle_px`` and
  ``res = resolution_m_per_px``.
* ``reference_offset_m`` is the reference point's (x, y) from the rear-axle centre (the vehicle
  frame of docs/files.md), so a controller can move the scan into its own frame.
* Pixel centres are at integer coordinates (OpenCV's convention).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from av4ev_cli.config import load_model
from av4ev_cli.errors import InputError
from av4ev_cli.perception.grass import MAX_KERNEL_PX
from av4ev_cli.schema import Finite, NonNeg, Positive, Strict

PosInt = Annotated[int, Field(strict=True, gt=0)]
OddInt = Annotated[int, Field(strict=True, ge=1, le=MAX_KERNEL_PX)]
Pair = tuple[Finite, Finite]
FEATURES = ("paper", "abs-bg")  # 0.6 g - b >= tau (paper); |b - g| > tau (the 2024 code)
# What a pipeline may be built for: its BEV grid and its rays are held in memory (tens of bytes a cell
# and a sample). The shipped calibration: 500x700 px, 500 samples a ray.
MAX_BEV_SIDE_PX = 2048  # each side of the BEV
MAX_RAY_SAMPLES = 5000  # max_range_m / resolution_m_per_px: the samples of one scan ray


def layout_problem(bev_size: tuple[int, int], resolution_m_per_px: float, max_range_m: float,
                   step_px: float = 1.0) -> tuple[str, str] | None:
    """(field, what is wrong) when a BEV of ``bev_size`` px or a scan ray of ``max_range_m`` at
    ``resolution_m_per_px`` (every ``step_px`` BEV px) is too large to build, else None."""
    bw, bh = bev_size
    if max(bw, bh) > MAX_BEV_SIDE_PX:
        return "bev_size", f"at most {MAX_BEV_SIDE_PX}x{MAX_BEV_SIDE_PX} pixels, got {bw}x{bh}"
    samples = max_range_m / (resolution_m_per_px * step_px)
    if not samples <= MAX_RAY_SAMPLES:
        return "max_range_m", (f"a scan ray of {max_range_m:g} m at {resolution_m_per_px:g} m a BEV pixel has "
                               f"{samples:.3g} samples, at most {MAX_RAY_SAMPLES} (max_range_m / "
                               "resolution_m_per_px); give a shorter range or a coarser resolution")
    return None


class Intrinsics(Strict):
    """Pinhole intrinsics at ``image_size``, pixels."""

    fx: Positive
    fy: Positive
    cx: Finite
    cy: Finite


class CameraControls(Strict):
    """What the camera must be locked to for ``tau`` to hold (null: not recorded)."""

    auto_exposure: bool = False
    exposure_us: Positive | None = None
    iso: Positive | None = None
    auto_white_balance: bool = False
    white_balance_k: Positive | None = None
    settle_s: NonNeg = 2.0  # let auto exposure / white balance settle, then lock


class BevCalibration(Strict):
    """Schema and model of a BEV calibration file."""

    name: Annotated[str, Field(min_length=1, strict=True)]
    source: Annotated[str, Field(strict=True)] = ""
    kind: Literal["bev-calibration"] = "bev-calibration"
    image_size: tuple[PosInt, PosInt]  # width, height the homography is for, px
    bev_size: tuple[PosInt, PosInt]  # width, height of the BEV, px
    resolution_m_per_px: Positive
    vehicle_px: Pair  # (u0, v0): the reference point's BEV pixel
    reference_point: Annotated[str, Field(strict=True)] = "ground below the camera"
    reference_offset_m: Pair = (0.0, 0.0)  # (x, y) of the reference point from the rear-axle centre
    homography: tuple[tuple[Finite, Finite, Finite], tuple[Finite, Finite, Finite], tuple[Finite, Finite, Finite]]
    image_points: list[Pair] | None = None  # the pairs the homography was fitted to (documentation)
    ground_points: list[Pair] | None = None
    rms_px: NonNeg | None = None
    rms_m: NonNeg | None = None
    intrinsics: Intrinsics | None = None
    distortion: list[Finite] | None = None  # OpenCV order k1 k2 p1 p2 [k3 ...]
    max_range_m: Positive = 20.0
    feature: Literal["paper", "abs-bg"] = "paper"
    tau: Finite = 10.0  # on 0-255 values after the blur
    blur_px: OddInt = 5  # Gaussian kernel at image_size, px (odd)
    open_px: OddInt = 5  # morphological open kernel at image_size, px (odd)
    close_px: OddInt = 9  # morphological close kernel at image_size, px (odd)
    camera_controls: CameraControls = CameraControls()

    @model_validator(mode="after")
    def _check(self) -> BevCalibration:
        problem = layout_problem(self.bev_size, self.resolution_m_per_px, self.max_range_m)
        if problem is not None:
            raise ValueError(f"{problem[0]}: {problem[1]}")
        h = np.asarray(self.homography, dtype=float)
        if abs(np.linalg.det(h)) < 1e-12 * max(1.0, float(np.abs(h).max()) ** 3):
            raise ValueError("homography: is singular")
        for key in ("blur_px", "open_px", "close_px"):
            if getattr(self, key) % 2 == 0:
                raise ValueError(f"{key}: must be odd, got {getattr(self, key)}")
        if (self.intrinsics is None) != (self.distortion is None):
            raise ValueError("intrinsics and distortion: give both or neither")
        if self.distortion is not None and len(self.distortion) not in (4, 5, 8, 12, 14):
            raise ValueError(f"distortion: expected 4, 5, 8, 12 or 14 coefficients, got {len(self.distortion)}")
        if (self.image_points is None) != (self.ground_points is None) or (
                self.image_points is not None and self.ground_points is not None
                and len(self.image_points) != len(self.ground_points)):
            raise ValueError("image_points and ground_points: must come together with the same length")
        return self

    # --- geometry -------------------------------------------------------------
    @property
    def H(self) -> np.ndarray:  # noqa: N802 - the usual name
        """3x3 homography, image px -> BEV px (float64)."""
        return np.asarray(self.homography, dtype=np.float64)

    def ground_to_bev(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) ground metres (x forward, y left) -> (N, 2) BEV px (u, v)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        u0, v0 = self.vehicle_px
        r = self.resolution_m_per_px
        return np.stack([u0 - xy[:, 1] / r, v0 - xy[:, 0] / r], axis=1)

    def bev_to_ground(self, uv: np.ndarray) -> np.ndarray:
        """(N, 2) BEV px -> (N, 2) ground metres (x forward, y left)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        u0, v0 = self.vehicle_px
        r = self.resolution_m_per_px
        return np.stack([(v0 - uv[:, 1]) * r, (u0 - uv[:, 0]) * r], axis=1)

    def camera_matrix(self) -> np.ndarray | None:
        if self.intrinsics is None:
            return None
        k = self.intrinsics
        return np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> BevCalibration:
        """The same calibration for the camera run at ``width`` x ``height`` (homography scaled).

        A pixel centre u at ``image_size`` sits at ``(u + 0.5) * s - 0.5`` at the new size, as
        cv2.resize maps it; kernel sizes scale with the width and stay odd.
        """
        w0, h0 = self.image_size
        if (width, height) == (w0, h0):
            return self
        sx, sy = width / w0, height / h0
        if abs(sx / sy - 1.0) > 0.02:
            raise InputError(f"frame is {width}x{height}, which does not have the aspect ratio of the calibration's "
                             f"{w0}x{h0}; expected a scaled copy of the same view", "image_size")
        s = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
        h_new = self.H @ np.linalg.inv(s)
        h_new /= h_new[2, 2] if abs(h_new[2, 2]) > 1e-12 else 1.0
        upd: dict = {"image_size": (width, height), "homography": tuple(tuple(float(x) for x in r) for r in h_new)}
        if self.image_points is not None:
            upd["image_points"] = [((u + 0.5) * sx - 0.5, (v + 0.5) * sy - 0.5) for u, v in self.image_points]
        if self.intrinsics is not None:
            k = self.intrinsics
            upd["intrinsics"] = Intrinsics(fx=k.fx * sx, fy=k.fy * sy, cx=(k.cx + 0.5) * sx - 0.5,
                                           cy=(k.cy + 0.5) * sy - 0.5)
        for key in ("blur_px", "open_px", "close_px"):
            k_px = getattr(self, key)
            upd[key] = max(1, int(round((k_px - 1) / 2 * sx)) * 2 + 1)
        return self.model_copy(update=upd)

    def bev_to_image(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) BEV px -> ((N, 2) raw image px, (N,) in front of the camera).

        Applies the lens distortion when the calibration has one, so the result indexes the
        camera's raw frame.
        """
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        hinv = np.linalg.inv(self.H)
        p = np.concatenate([uv, np.ones((len(uv), 1))], axis=1) @ hinv.T
        w = p[:, 2]
        # The side of the horizon the calibration's own points lie on is "in front".
        front = w * self._front_sign() > 1e-12
        safe = np.where(np.abs(w) < 1e-12, 1e-12, w)
        img = p[:, :2] / safe[:, None]
        if self.intrinsics is not None and self.distortion is not None:
            img = self._distort(img)
        return img, front

    def _front_sign(self) -> float:
        """Sign of w (BEV -> image) on the visible ground: that of the bottom-centre image pixel.

        An image point q maps to H q = (a, b, c); going back, H^-1 (a/c, b/c, 1) = q / c, so the
        ground the camera sees is where the back-projected w has the sign of c there.
        """
        w0, h0 = self.image_size
        c = (self.H @ np.array([(w0 - 1) / 2.0, h0 - 1.0, 1.0]))[2]
        return 1.0 if c >= 0 else -1.0

    def _distort(self, pts: np.ndarray) -> np.ndarray:
        import cv2

        k = self.camera_matrix()
        assert k is not None and self.distortion is not None
        x = (pts[:, 0] - k[0, 2]) / k[0, 0]
        y = (pts[:, 1] - k[1, 2]) / k[1, 1]
        obj = np.stack([x, y, np.ones_like(x)], axis=1).reshape(-1, 1, 3)
        out, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), k, np.asarray(self.distortion, dtype=np.float64))
        return out.reshape(-1, 2)

    def horizon_v(self) -> float | None:
        """Image row of the horizon at the image centre column (undistorted px), None if the ground
        fills every row of the image."""
        h = self.H
        w0, h0 = self.image_size
        # w(u, v) = h20 u + h21 v + h22 = 0
        if abs(h[2, 1]) < 1e-15:
            return None
        v = -(h[2, 0] * (w0 / 2.0) + h[2, 2]) / h[2, 1]
        return float(v)


def load_calibration(path: Path) -> BevCalibration:
    """Read and validate a BEV calibration file."""
    cal = load_model(BevCalibration, path)
    return cal


def ground_to_bev_matrix(vehicle_px: tuple[float, float], res: float) -> np.ndarray:
    """3x3 affine map ground (x, y, 1) -> BEV (u, v, 1)."""
    u0, v0 = vehicle_px
    return np.array([[0.0, -1.0 / res, u0], [-1.0 / res, 0.0, v0], [0.0, 0.0, 1.0]])


HEADER = """\
# AV4EV BEV calibration, written by av4ev calibrate-bev (docs/perception.md).
# homography: image px (u, v, 1) -> BEV px at image_size. BEV pixel of a ground point
# (x forward, y left, metres from the reference point): u = u0 - y / res, v = v0 - x / res,
# (u0, v0) = vehicle_px, res = resolution_m_per_px. reference_offset_m: the reference point's
# (x, y) from the rear-axle centre. tau, blur_px, open_px, close_px: see av4ev tune-grass.
"""


def calibration_text(cal: BevCalibration, header: str = HEADER) -> str:
    """YAML text of a calibration (plain keys in the schema's order), with a comment header."""
    from av4ev_cli.config import dump_yaml

    data = cal.model_dump(mode="json")
    return header + dump_yaml(_flow_lists(data))


def _flow_lists(data: object) -> object:
    """Short lists of numbers in flow style ([a, b]) so the file reads like the shipped one."""
    from ruamel.yaml.comments import CommentedMap, CommentedSeq

    if isinstance(data, dict):
        m = CommentedMap()
        for k, v in data.items():
            m[k] = _flow_lists(v)
        return m
    if isinstance(data, list):
        s = CommentedSeq([_flow_lists(v) for v in data])
        if all(isinstance(v, (int, float)) for v in data):
            s.fa.set_flow_style()
        return s
    return data
