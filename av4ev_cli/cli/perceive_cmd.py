"""``av4ev perceive``: run the grass -> BEV -> scan pipeline on one frame (and helpers the
perception commands share: calibration lookup, output checks)."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, check_output
from av4ev_cli.errors import InputError

DEFAULT_CALIBRATION = "oakd-bev"
CALIBRATION = typer.Option(DEFAULT_CALIBRATION, "--calibration", metavar="NAME|FILE",
                           help="BEV calibration: a name in ./calibrations, the user's folder or the shipped set, "
                                "or a YAML path.")


def open_calibration(ref: str):  # -> BevCalibration
    """Load a calibration by name or path (names as for vehicles and tracks)."""
    from av4ev_cli.perception.calibration import load_calibration

    return load_calibration(get_env().search("calibrations").resolve(ref, "calibration"))


def calibration_path(ref: str) -> Path:
    return get_env().search("calibrations").resolve(ref, "calibration")


def check_calibration_out(path: Path | None, force: bool = False, inputs: tuple = (), update: bool = False) -> None:
    """``-o`` of a calibration, checked before any work: a missing ``calibrations/`` folder is made for an
    output under it (one level only), as ``tracks/`` is for a track."""
    if path is not None:
        check_output(path, "-o", inputs=inputs, force=force, update=update,
                     make_folder=not update and Path(path).parent.name == "calibrations")


def check_picture(path: Path | None, flag: str, force: bool = False, inputs: tuple = ()) -> None:
    """An optional picture output (``--overlay``, ``--preview``, ``--sheet``): a suffix cv2 can write
    (.png, .jpg, ...; it picks the format), then as any output."""
    if path is not None:
        from av4ev_cli.perception.draw import picture_suffix

        picture_suffix(path, f"{flag} {path}")
        check_output(path, flag, inputs=inputs, force=force)


def perceive(
    image: Path = typer.Argument(..., help="Camera frame (PNG or JPEG), BGR colour.", dir_okay=False),
    calibration: str = CALIBRATION,
    overlay: Path = typer.Option(None, "--overlay", metavar="OUT.png", dir_okay=False,
                                 help="Write the frame with its grass mask beside the BEV and the scan rays "
                                      "(the suffix picks the format: .png, .jpg, ...)."),
    tau: float = typer.Option(None, "--tau", metavar="T", help="Grass threshold on 0.6 g - b (0-255), "
                              "instead of the calibration's."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --overlay file."),
    json_out: bool = JSON,
) -> None:
    """Run the paper's grass -> BEV -> 361-ray scan pipeline on one frame and show what the kart sees.

    Example: av4ev perceive frame.png --calibration oakd-bev --overlay seen.png
    """
    import time

    import numpy as np

    from av4ev_cli.files import atomic_write_bytes
    from av4ev_cli.log.images import read_image
    from av4ev_cli.perception.draw import encode_picture
    from av4ev_cli.perception.draw import overlay as draw_overlay
    from av4ev_cli.perception.pipeline import Perception

    env = get_env()
    if tau is not None and not np.isfinite(tau):
        raise InputError(f"must be a finite number, got {tau}", "--tau")
    check_picture(overlay, "--overlay", force, inputs=(image,))
    cal = open_calibration(calibration)
    frame = read_image(image)
    h, w = frame.shape[:2]
    try:
        pipe = Perception(cal, w, h, tau=tau)
    except InputError as exc:
        raise InputError(exc.detail, str(image) if exc.where in ("image_size", "frame") else exc.where) from None
    pipe(frame)  # first call warms the caches; time the second
    t0 = time.perf_counter()
    res, _ = pipe.run(frame)
    ms = (time.perf_counter() - t0) * 1e3
    scan = res.scan
    out = {"image": str(image), "calibration": cal.name, "size": [w, h], **scan.as_json(),
           "tau": pipe.grass.tau, "time_ms": round(ms, 3), "stage_ms": {k: round(v, 3) for k, v in res.stage_ms.items()},
           "reference_offset_m": list(cal.reference_offset_m)}
    if overlay is not None:
        atomic_write_bytes(overlay, encode_picture(draw_overlay(frame, pipe, res.mask, scan), overlay))
        out["overlay"] = str(overlay)
    if json_out:
        env.print_json(out)
        return
    st = scan.status
    names = scan.status_names()
    hits = np.nonzero(st == 0)[0]
    env.info(f"{image}: {w}x{h}, calibration {cal.name}, tau {pipe.grass.tau:g}, {ms:.2f} ms")
    env.info(f"rays: {names.count('hit')} hit, {names.count('free')} free, {names.count('unseen')} unseen "
             f"({int(np.isnan(scan.ranges_m).sum())} never enter the camera's view)")
    if len(hits):
        near = hits[np.argmin(scan.ranges_m[hits])]
        env.info(f"nearest grass: {scan.ranges_m[near]:.2f} m at {np.rad2deg(scan.angles_rad[near]):+.1f} deg")
    if overlay is not None:
        env.info(f"wrote {overlay}")
