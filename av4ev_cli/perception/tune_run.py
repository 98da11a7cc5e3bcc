"""``tune-grass``'s work without a terminal: the frames (and their masks), the choice of tau, the
contact sheet and the calibration file written with it.

What is printed, and the flags the errors name, stay in :mod:`av4ev_cli.cli.tune_cmd`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.perception import tune
from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.pipeline import Perception

SHEET_TAU_STEPS = (-10.0, -5.0, 0.0, 5.0, 10.0)  # the taus around the choice shown without masks and on the sheet
SHEET_FRAMES = 2  # frames on the contact sheet


@dataclass
class TuneFrames:
    """The frames to tune on (BGR uint8), their names, and their truth masks (uint8, nonzero = grass;
    empty without masks)."""

    images: list[np.ndarray] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    truths: list[np.ndarray] = field(default_factory=list)


def read_tune_frames(inputs: list[str], topic: str | None, every: int, max_frames: int,
                     masks: Path | None) -> TuneFrames:
    """Every ``every``-th frame of ``inputs`` (files, folders, globs, MCAP logs), at most ``max_frames``,
    and with ``masks`` the PNG of the same name in that folder for each. InputError (``--masks``) for
    a missing mask or masks asked for MCAP frames."""
    from av4ev_cli.log.images import frames as read_frames
    from av4ev_cli.log.images import read_mask

    out = TuneFrames()
    for i, fr in enumerate(read_frames(inputs, topic)):
        if i % every:
            continue
        out.images.append(fr.image)
        out.names.append(fr.name)
        if len(out.images) >= max_frames:
            break
    if masks is not None:
        for name, img in zip(out.names, out.images, strict=True):
            if "#" in name:
                raise InputError("--masks works with image files, not MCAP frames", "--masks")
            mp = masks / (Path(name).stem + ".png")
            if not mp.exists():  # anything else (a folder, a FIFO) the reader refuses by name
                raise InputError(f"no mask for {Path(name).name} (expected {mp})", "--masks")
            out.truths.append(read_mask(mp, img.shape[:2]).astype(np.uint8))
    return out


def pipelines(cal: BevCalibration, frames: TuneFrames) -> list[Perception]:
    """One perception pipeline per frame (shared by the frames of one size). InputError
    (``image_size``/``frame``: the frame's name) when a frame does not fit the calibration."""
    cache: dict[tuple[int, int], Perception] = {}
    pipes = []
    for name, img in zip(frames.names, frames.images, strict=True):
        wh = (img.shape[1], img.shape[0])
        if wh not in cache:
            try:
                cache[wh] = Perception(cal, wh[0], wh[1])
            except InputError as exc:
                if exc.where in ("image_size", "frame"):
                    raise InputError(exc.detail, name) from None
                raise
        pipes.append(cache[wh])
    return pipes


def choose_tau(cal: BevCalibration, pipes: list[Perception], frames: TuneFrames, pinned_tau: float | None,
               taus: np.ndarray, with_masks: bool) -> dict:
    """tau and how it was chosen, as ``tune-grass --json`` reports it: with masks the best mean IoU of
    the sweep over ``taus`` (only ``pinned_tau`` when given), without the Otsu threshold (or
    ``pinned_tau``) and the grass share and hit rays around it."""
    out: dict = {"frames": len(frames.images), "calibration": cal.name}
    if with_masks:
        sweep_taus = np.array([pinned_tau]) if pinned_tau is not None else taus
        rows = tune.sweep(pipes, frames.images, frames.truths, sweep_taus)
        pick = tune.best(rows)
        out.update({"tau": pick.tau, "method": "pinned" if pinned_tau is not None else "masks",
                    "mean_iou": pick.iou, "precision": pick.precision, "recall": pick.recall,
                    "table": [r.as_json() for r in rows]})
    else:
        values = [p.grass.value(p.crop(f)) for p, f in zip(pipes, frames.images, strict=True)]
        chosen = float(pinned_tau) if pinned_tau is not None else round(tune.otsu(values), 2)
        out.update({"tau": chosen, "method": "pinned" if pinned_tau is not None else "auto", "mean_iou": None,
                    "table": tune.auto_table(pipes, frames.images, taus_around(chosen))})
    out.update({"feature": cal.feature, "blur_px": cal.blur_px, "open_px": cal.open_px, "close_px": cal.close_px})
    return out


def taus_around(tau: float) -> list[float]:
    """The taus of the auto table and the contact sheet: tau - 10, - 5, tau, + 5, + 10."""
    return [tau + d for d in SHEET_TAU_STEPS]


def sheet_png(frames: TuneFrames, pipes: list[Perception], tau: float, name: Path | str = "sheet.png") -> bytes:
    """The contact sheet (image | mask | BEV | scan) of the first frames at the taus around ``tau``, in the
    format ``name``'s suffix names (PNG by default)."""
    from av4ev_cli.perception.draw import contact_sheet, encode_picture, sheet_row

    rows = [sheet_row(frames.images[i], pipes[i], t) for i in range(min(SHEET_FRAMES, len(frames.images)))
            for t in taus_around(tau)]
    return encode_picture(contact_sheet(rows), name)


@dataclass(frozen=True)
class CameraLock:
    """The camera settings the frames were taken with (None: not given), locked in ``camera_controls``."""

    exposure_us: float | None = None
    iso: float | None = None
    white_balance_k: float | None = None

    def controls(self, cal: BevCalibration) -> dict:
        """The calibration's ``camera_controls`` with these set, and auto exposure / white balance off
        when their value is given."""
        controls = cal.camera_controls.model_dump()
        for key, val in (("exposure_us", self.exposure_us), ("iso", self.iso),
                         ("white_balance_k", self.white_balance_k)):
            if val is not None:
                controls[key] = float(val)
        if self.exposure_us is not None:
            controls["auto_exposure"] = False
        if self.white_balance_k is not None:
            controls["auto_white_balance"] = False
        return controls


def store_tau(output: Path, cal: BevCalibration, tau: float, lock: CameraLock, update: bool) -> None:
    """Write tau, the kernels and the camera controls into ``output``: updated in place when ``update``
    (every other key and the comments kept; the result is checked first), else a copy of ``cal``
    named after the file."""
    from av4ev_cli.config import read_yaml, update_yaml, validate
    from av4ev_cli.files import atomic_write_text
    from av4ev_cli.perception.calibration import calibration_text

    controls = lock.controls(cal)
    updates = {"tau": float(tau), "blur_px": cal.blur_px, "open_px": cal.open_px, "close_px": cal.close_px,
               "camera_controls": controls}
    if update:
        current = read_yaml(output)
        if not isinstance(current, dict):
            raise InputError("top level must be a mapping", str(output))
        validate(BevCalibration, {**current, **updates}, str(output))  # refuse to write a broken file
        update_yaml(output, updates)
    else:
        new = cal.model_copy(update={**updates, "camera_controls": type(cal.camera_controls)(**controls),
                                     "name": output.stem})
        atomic_write_text(output, calibration_text(new))
