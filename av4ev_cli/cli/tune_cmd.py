"""``av4ev tune-grass``: choose the grass threshold tau (and kernels) and write it into a calibration."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, as_flags, positive
from av4ev_cli.cli.perceive_cmd import DEFAULT_CALIBRATION, calibration_path, check_out, open_calibration
from av4ev_cli.errors import InputError


def tune_grass(
    images: list[str] = typer.Argument(..., help="Frames: image files, folders, globs, or MCAP logs with a "
                                       "foxglove.CompressedImage channel."),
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
    topic: str = typer.Option(None, "--topic", help="MCAP topic to read (default: every CompressedImage channel)."),
    max_frames: int = typer.Option(40, "--max-frames", metavar="N",
                                   help="Use at most N frames (they are held in memory)."),
    every: int = typer.Option(1, "--every", metavar="N", help="Use every N-th frame (thin out a long log)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="Calibration to write tau into: updated in place if it exists (other keys "
                                     "kept), else a copy of --calibration with the new values."),
    sheet: Path = typer.Option(None, "--sheet", metavar="OUT.png", dir_okay=False,
                               help="Contact sheet: image | mask | BEV | scan for taus around the choice."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --sheet file."),
    json_out: bool = JSON,
) -> None:
    """Choose the grass threshold tau on the paper's 0.6 g - b scale and store it in a calibration.

    With --masks: sweep --range and take the best mean IoU. Without: Otsu on the feature, and a
    contact sheet to confirm by eye.

    Examples:
      av4ev tune-grass frames/ --masks masks/ -o calibrations/mykart.yaml
      av4ev tune-grass run.mcap --sheet sheet.png --exposure-us 8000 --white-balance 5500 -o calibrations/mykart.yaml
    """
    import numpy as np

    from av4ev_cli.config import update_yaml
    from av4ev_cli.files import atomic_write_bytes, atomic_write_text
    from av4ev_cli.log.images import frames as read_frames
    from av4ev_cli.log.images import read_mask
    from av4ev_cli.perception import tune
    from av4ev_cli.perception.calibration import BevCalibration, calibration_text
    from av4ev_cli.perception.draw import contact_sheet, encode_png, sheet_row
    from av4ev_cli.perception.grass import MAX_KERNEL_PX, odd_px
    from av4ev_cli.perception.pipeline import Perception

    env = get_env()
    if tau is not None and not np.isfinite(tau):
        raise InputError(f"must be a finite number, got {tau}", "--tau")
    if max_frames < 1:
        raise InputError(f"must be at least 1, got {max_frames}", "--max-frames")
    if every < 1:
        raise InputError(f"must be at least 1, got {every}", "--every")
    for v, f in ((blur_px, "--blur-px"), (open_px, "--open-px"), (close_px, "--close-px")):
        if v is not None:
            odd_px(v, f, MAX_KERNEL_PX)
    for v2, f2 in ((exposure_us, "--exposure-us"), (iso, "--iso"), (white_balance, "--white-balance")):
        if v2 is not None:
            positive(v2, f2)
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
    check_out(output, "-o", update=update)
    check_out(sheet, "--sheet", force)

    frames, names = [], []
    for i, fr in enumerate(read_frames(images, topic)):
        if i % every:
            continue
        frames.append(fr.image)
        names.append(fr.name)
        if len(frames) >= max_frames:
            break
    truths = []
    if masks is not None:
        for name, img in zip(names, frames, strict=True):
            if "#" in name:
                raise InputError("--masks works with image files, not MCAP frames", "--masks")
            mp = masks / (Path(name).stem + ".png")
            if not mp.is_file():
                raise InputError(f"no mask for {Path(name).name} (expected {mp})", "--masks")
            truths.append(read_mask(mp, img.shape[:2]).astype(np.uint8))
    cache: dict[tuple[int, int], Perception] = {}
    pipes = []
    for name, img in zip(names, frames, strict=True):
        wh = (img.shape[1], img.shape[0])
        if wh not in cache:
            with as_flags({"image_size": name, "frame": name}):
                cache[wh] = Perception(cal, wh[0], wh[1])
        pipes.append(cache[wh])

    out: dict = {"frames": len(frames), "calibration": cal.name}
    if masks is not None:
        sweep_taus = np.array([tau]) if tau is not None else taus
        rows = tune.sweep(pipes, frames, truths, sweep_taus)
        pick = tune.best(rows)
        chosen, method = pick.tau, ("pinned" if tau is not None else "masks")
        out.update({"tau": chosen, "method": method, "mean_iou": pick.iou, "precision": pick.precision,
                    "recall": pick.recall, "table": [r.as_json() for r in rows]})
    else:
        values = [p.grass.value(p.crop(f)) for p, f in zip(pipes, frames, strict=True)]
        chosen = float(tau) if tau is not None else round(tune.otsu(values), 2)
        method = "pinned" if tau is not None else "auto"
        around = [chosen + d for d in (-10.0, -5.0, 0.0, 5.0, 10.0)]
        out.update({"tau": chosen, "method": method, "mean_iou": None,
                    "table": tune.auto_table(pipes, frames, around)})
    out.update({"feature": cal.feature, "blur_px": cal.blur_px, "open_px": cal.open_px, "close_px": cal.close_px})

    if sheet is not None:
        around = [chosen + d for d in (-10.0, -5.0, 0.0, 5.0, 10.0)]
        rows_img = [sheet_row(frames[i], pipes[i], t) for i in range(min(2, len(frames))) for t in around]
        atomic_write_bytes(sheet, encode_png(contact_sheet(rows_img)))
        out["sheet"] = str(sheet)
    if output is not None:
        controls = cal.camera_controls.model_dump()
        for key, val in (("exposure_us", exposure_us), ("iso", iso), ("white_balance_k", white_balance)):
            if val is not None:
                controls[key] = float(val)
        if exposure_us is not None:
            controls["auto_exposure"] = False
        if white_balance is not None:
            controls["auto_white_balance"] = False
        updates = {"tau": float(chosen), "blur_px": cal.blur_px, "open_px": cal.open_px, "close_px": cal.close_px,
                   "camera_controls": controls}
        if update:
            from av4ev_cli.config import read_yaml, validate

            current = read_yaml(output)
            if not isinstance(current, dict):
                raise InputError("top level must be a mapping", str(output))
            validate(BevCalibration, {**current, **updates}, str(output))  # refuse to write a broken file
            update_yaml(output, updates)
        else:
            new = cal.model_copy(update={**updates, "camera_controls": type(cal.camera_controls)(**controls),
                                         "name": output.stem})
            atomic_write_text(output, calibration_text(new))
        out["output"] = str(output)
        out["updated"] = bool(update)
    out["calibration_file"] = str(cal_file)
    if json_out:
        env.print_json(out)
        return
    from rich.table import Table

    if masks is not None:
        table = Table("tau", "mean IoU", "precision", "recall", title=f"tau sweep over {len(frames)} frame(s)")
        rows_j = out["table"]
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
        for r in out["table"]:
            table.add_row(f"{r['tau']:g}", f"{r['grass_share']:.3f}", f"{r['hit_rays']:.1f}")
        env.console.print(table)
        env.info(f"tau {chosen:g} ({'Otsu on 0.6 g - b' if method == 'auto' else method}); check the contact sheet")
    for key in ("output", "sheet"):
        if key in out:
            env.info(f"{'updated' if key == 'output' and update else 'wrote'} {out[key]}")
