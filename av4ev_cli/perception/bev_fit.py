"""``calibrate-bev``'s work without a terminal: a fitted homography made into a checked calibration,
its files, and the summary the command reports.

The fit itself is :func:`av4ev_cli.perception.homography.fit_homography`; the options and what is
printed stay in :mod:`av4ev_cli.cli.calibrate_cmd`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.homography import Fit

MAX_STORED_PAIRS = 64  # more pairs (a board) are not copied into the file


@dataclass(frozen=True)
class Lens:
    """Pinhole intrinsics (px, at the image size) and OpenCV distortion coefficients (k1 k2 p1 p2 [k3 ...])."""

    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...]

    def camera_matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def distortion_array(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)

    def calibration_fields(self) -> dict:
        """The ``intrinsics`` and ``distortion`` keys of a calibration file."""
        return {"intrinsics": {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy},
                "distortion": list(self.distortion)}


@dataclass(frozen=True)
class BevLayout:
    """The BEV a calibration makes: size (px), metres per pixel, the reference point's BEV pixel
    (u0, v0), the reference point from the rear-axle centre (m, x forward, y left), the scan range (m)."""

    bev_size: tuple[int, int]
    resolution_m_per_px: float
    vehicle_px: tuple[float, float]
    reference_offset_m: tuple[float, float]
    max_range_m: float


def fit_source(board: str | None, n_pairs: int, method: str, image: Path | None) -> str:
    """The calibration's ``source`` line: how it was fitted."""
    how = f"checkerboard {board}" if board is not None else "point pairs"
    return (f"av4ev calibrate-bev: {how}, {n_pairs} pairs, {method} fit"
            + (f", image {image.name}" if image is not None else ""))


def calibration_from_fit(name: str, source: str, image_size: tuple[int, int], layout: BevLayout, fit: Fit,
                         image_pts: np.ndarray, ground_pts: np.ndarray, lens: Lens | None) -> BevCalibration:
    """The calibration of a fit (the pairs kept in the file when there are at most 64), checked to
    see some ground within its scan range (InputError ``calibration`` if not)."""
    from av4ev_cli.perception.pipeline import Perception

    keep = len(image_pts) <= MAX_STORED_PAIRS
    cal = _checked(dict(
        name=name, source=source, image_size=image_size, bev_size=layout.bev_size,
        resolution_m_per_px=layout.resolution_m_per_px,
        vehicle_px=(float(layout.vehicle_px[0]), float(layout.vehicle_px[1])),
        reference_offset_m=(float(layout.reference_offset_m[0]), float(layout.reference_offset_m[1])),
        homography=tuple(tuple(float(x) for x in r) for r in fit.homography),
        image_points=[(float(u), float(v)) for u, v in image_pts] if keep else None,
        ground_points=[(float(x), float(y)) for x, y in ground_pts] if keep else None,
        rms_px=fit.rms_px, rms_m=fit.rms_m, max_range_m=layout.max_range_m,
        **(lens.calibration_fields() if lens is not None else {})))
    Perception(cal, image_size[0], image_size[1])  # the BEV must see some ground within max_range_m
    return cal


def _checked(fields: dict) -> BevCalibration:
    """The calibration of ``fields``, validated as a file is: InputError of one line whose ``where`` is
    the field at fault (``bev_size``, ``reference_offset_m``, ...), for the command to name its option."""
    import re

    from pydantic import ValidationError

    from av4ev_cli.config import format_validation_error

    try:
        return BevCalibration(**fields)
    except ValidationError as exc:
        msg = format_validation_error(exc)
        field = re.match(r"[a-z_]+", msg)
        raise InputError(msg, field.group(0) if field else "calibration") from None


def write_files(cal: BevCalibration, output: Path | None, preview: Path | None, frame: np.ndarray | None,
                image_pts: np.ndarray, ground_pts: np.ndarray) -> None:
    """The calibration YAML (``output``) and the preview picture (``preview``, in the format its suffix
    names: the BEV with a metric grid beside the image with the ground grid), each when asked for."""
    from av4ev_cli.files import atomic_write_bytes, atomic_write_text
    from av4ev_cli.perception.calibration import calibration_text
    from av4ev_cli.perception.draw import encode_picture
    from av4ev_cli.perception.draw import preview as draw_preview

    if output is not None:
        atomic_write_text(output, calibration_text(cal))
    if preview is not None:
        atomic_write_bytes(preview, encode_picture(draw_preview(cal, frame, image_pts, ground_pts), preview))


def fit_summary(cal: BevCalibration, fit: Fit, n_pairs: int, output: Path | None, preview: Path | None) -> dict:
    """What ``calibrate-bev --json`` prints."""
    return {"homography": [[float(x) for x in r] for r in fit.homography], "rms_px": fit.rms_px,
            "rms_m": fit.rms_m, "image_size": list(cal.image_size), "bev_size": list(cal.bev_size),
            "resolution_m_per_px": cal.resolution_m_per_px, "vehicle_px": list(cal.vehicle_px),
            "reference_offset_m": list(cal.reference_offset_m), "n_points": int(n_pairs),
            "inliers": int(fit.inliers.sum()), "method": fit.method, "horizon_v": cal.horizon_v(),
            "output": str(output) if output is not None else None,
            "preview": str(preview) if preview is not None else None}
