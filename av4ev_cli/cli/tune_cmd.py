"""``av4ev tune-grass``: choose the grass threshold tau (and kernels) and write it into a calibration."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, positive
from av4ev_cli.cli.perceive_cmd import (
    DEFAULT_CALIBRATION,
    calibration_path,
    check_calibration_out,
    check_picture,
    open_calibration,
)
from av4ev_cli.errors import InputError
from av4ev_cli.files import atomic_write_bytes


def tune_grass(
    images: list[str] = typer.Argument(..., help="Frames: image files, folders, globs, MCAP logs with a "
                                       "foxglove.CompressedImage channel, or ROS 2 recordings (rosbag2 folder, "
                                       ".db3, MCAP) with sensor_msgs Image or CompressedImage."),
    masks: Path = typer.Option(None, "--masks", metavar="DIR", file_okay=False,
                               help="Ground-truth masks: for each image a PNG of the same name, nonzero = grass."),
    calibration: str = typer.Option(None, "--calibration", metavar="NAME|FILE",
                                    help="BEV calibration to tune with (default: the existing -o file, else oakd-bev)."),
    tau_range: str = typer.Option("-30:80", "--range", metavar="A:B[:STEP]", help="Taus to sweep with --masks."),
    tau: float = typer.Option(None, "--tau", metavar="T", help="Pin tau instead of choosing it."),
    blur_px: int = typer.Option(None, "--blur-px", metavar="K", help="Gaussian kernel (odd px at the "
                                "calibration's image size)."),
    open_px: int = typer.Option(None, "--open-px", metavar="K", help="Open kernel (odd px)."),
    close_px: int = typer.Option(None, "--close-px", metavar="K", help="Close kernel (odd px)."),
    exposure_us: float = typer.Option(None, "--exposure-us", metavar="US",
                                      help="Locked exposure the frames were taken with, microseconds."),
    iso: float = typer.Option(None, "--iso", help="Locked sensor sensitivity (ISO) of the frames."),
    white_balance: float = typer.Option(None, "--white-balance", metavar="K",
                                        help="Locked white balance of the frames, kelvin."),
    topic: str = typer.Option(None, "--topic", metavar="[camera=]/NAME",
                              help="Image topic of a recording (default /color/image, else every image topic)."),
    max_frames: int = typer.Option(40, "--max-frames", metavar="N",
                                   help="Use at most N frames (they are held in memory)."),
    every: int = typer.Option(1, "--every", metavar="N", help="Use every N-th frame (thin out a long log)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="Calibration to write tau into: updated in place if it exists (other keys "
                                     "kept), else a copy of --calibration with the new values (a missing calibrations/ "
                                     "folder is made)."),
    sheet: Path = typer.Option(None, "--sheet", metavar="OUT.png", dir_okay=False,
                               help="Contact sheet: image | mask | BEV | scan for taus around the choice (the suffix "
                                    "picks the format: .png, .jpg, ...)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --sheet file."),
    json_out: bool = JSON,
) -> None:
    """Choose the grass threshold tau on the paper's 0.6 g - b scale and store it in a calibration.

    With --masks: sweep --range and take the best mean IoU. Without: Otsu on the feature, and a
    contact sheet to confirm by eye.

    Examples:
      av4ev tune-grass frames/ --masks masks/ -o calibrations/mykart.yaml
      av4ev tune-grass run.mcap --sheet sheet.png --exposure-us 8000 --white-balance 5500 -o calibrations/mykart.yaml
      av4ev tune-grass old_bag/ --topic camera=/color/image -o calibrations/mykart.yaml
    """
    from av4ev_cli.perception import tune
    from av4ev_cli.perception.tune_run import CameraLock, choose_tau, pipelines, read_tune_frames, sheet_png, store_tau

    env = get_env()
    _check_options(tau, max_frames, every, (blur_px, open_px, close_px), (exposure_us, iso, white_balance))
    taus = tune.parse_range(tau_range, "--range")
    if masks is not None and not masks.is_dir():
        raise InputError("folder not found", f"--masks {masks}")
    update = output is not None and output.exists()
    if calibration is None:
        calibration = str(output) if update and output is not None else DEFAULT_CALIBRATION
    cal_file = calibration_path(calibration)
    cal = open_calibration(calibration)
    kernels = {k: v for k, v in (("blur_px", blur_px), ("open_px", open_px), ("close_px", close_px)) if v is not None}
    if kernels:
        cal = cal.model_copy(update=kernels)
    check_calibration_out(output, update=update)
    check_picture(sheet, "--sheet", force)

    frames = read_tune_frames(images, topic, every, max_frames, masks)
    pipes = pipelines(cal, frames)
    out = choose_tau(cal, pipes, frames, tau, taus, with_masks=masks is not None)
    if sheet is not None:
        atomic_write_bytes(sheet, sheet_png(frames, pipes, out["tau"], sheet))
        out["sheet"] = str(sheet)
    if output is not None:
        store_tau(output, cal, out["tau"], CameraLock(exposure_us, iso, white_balance), update)
        out["output"] = str(output)
        out["updated"] = bool(update)
    out["calibration_file"] = str(cal_file)
    if json_out:
        env.print_json(out)
        return
    _print_result(out, with_masks=masks is not None, update=update)


def _check_options(tau: float | None, max_frames: int, every: int, kernels_px: tuple[int | None, ...],
                   camera: tuple[float | None, ...]) -> None:
    """InputError for a bad --tau, --max-frames, --every, kernel (odd px) or camera setting (> 0)."""
    import math

    from av4ev_cli.perception.grass import MAX_KERNEL_PX, odd_px

    if tau is not None and not math.isfinite(tau):
        raise InputError(f"must be a finite number, got {tau}", "--tau")
    if max_frames < 1:
        raise InputError(f"must be at least 1, got {max_frames}", "--max-frames")
    if every < 1:
        raise InputError(f"must be at least 1, got {every}", "--every")
    for v, f in zip(kernels_px, ("--blur-px", "--open-px", "--close-px"), strict=True):
        if v is not None:
            odd_px(v, f, MAX_KERNEL_PX)
    for v2, f2 in zip(camera, ("--exposure-us", "--iso", "--white-balance"), strict=True):
        if v2 is not None:
            positive(v2, f2)


def _print_result(out: dict, with_masks: bool, update: bool) -> None:
    """The sweep (or the auto table) on the terminal, the choice, and what was written."""
    from rich.table import Table

    env = get_env()
    chosen, method, rows_j = out["tau"], out["method"], out["table"]
    if with_masks:
        table = Table("tau", "mean IoU", "precision", "recall", title=f"tau sweep over {out['frames']} frame(s)")
        show = {0, len(rows_j) - 1} | set(range(0, len(rows_j), max(1, len(rows_j) // 16)))
        ibest = next(i for i, r in enumerate(rows_j) if r["tau"] == chosen)
        show |= {i for i in range(ibest - 2, ibest + 3) if 0 <= i < len(rows_j)}
        for i in sorted(show):
            r = rows_j[i]
            mark = " <" if i == ibest else ""
            table.add_row(f"{r['tau']:g}{mark}", f"{r['iou']:.4f}", f"{r['precision']:.4f}", f"{r['recall']:.4f}")
        env.console.print(table)
        env.info(f"tau {chosen:g} ({method}): mean IoU {out['mean_iou']:.4f}")
    else:
        table = Table("tau", "grass share", "hit rays", title=f"around tau {chosen:g} ({method})")
        for r in rows_j:
            table.add_row(f"{r['tau']:g}", f"{r['grass_share']:.3f}", f"{r['hit_rays']:.1f}")
        env.console.print(table)
        env.info(f"tau {chosen:g} ({'Otsu on 0.6 g - b' if method == 'auto' else method}); check the contact sheet")
    for key in ("output", "sheet"):
        if key in out:
            env.info(f"{'updated' if key == 'output' and update else 'wrote'} {out[key]}")
