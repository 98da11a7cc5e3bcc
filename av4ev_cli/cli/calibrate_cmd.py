"""``av4ev calibrate-bev``: fit the image -> BEV homography from point pairs or a checkerboard."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from av4ev_cli import parse
from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, as_flags, positive
from av4ev_cli.cli.perceive_cmd import check_calibration_out, check_picture
from av4ev_cli.errors import InputError

if TYPE_CHECKING:
    import numpy as np

    from av4ev_cli.perception.bev_fit import Lens


def calibrate_bev(
    image: Path = typer.Argument(None, help="Camera frame of the ground points or the board (PNG/JPEG).",
                                 dir_okay=False),
    image_points: str = typer.Option(None, "--image-points", metavar='"U,V U,V ..."',
                                     help="Image pixels of the ground points (4: exact fit; more: robust fit)."),
    ground_points: str = typer.Option(None, "--ground-points", metavar='"X,Y X,Y ..."',
                                      help="Ground points in metres from the reference point: x forward, y left."),
    checkerboard: str = typer.Option(None, "--checkerboard", metavar="COLSxROWS",
                                     help="Detect a board flat on the ground instead (inner corners, e.g. 7x5)."),
    square: float = typer.Option(None, "--square", metavar="M", help="Board square size, metres."),
    board_origin: str = typer.Option(None, "--board-origin", metavar="X,Y[,YAW]",
                                     help="Ground position (m) of the board's inner corner nearest the kart on its "
                                          "left, and the board's yaw (deg, counter-clockwise)."),
    image_size: str = typer.Option(None, "--image-size", metavar="WxH",
                                   help="Camera frame size when no IMAGE is given (must match IMAGE if both)."),
    resolution: float = typer.Option(0.04, "--resolution", metavar="M", help="BEV resolution, metres per pixel."),
    bev_size: str = typer.Option("500x700", "--bev-size", metavar="WxH", help="BEV size in pixels."),
    vehicle_px: str = typer.Option(None, "--vehicle-px", metavar="U0,V0",
                                   help="BEV pixel of the reference point (default: bottom centre)."),
    reference_offset: str = typer.Option(None, "--reference-offset", metavar="X,Y",
                                         help="Reference point from the rear-axle centre, metres (default: the "
                                              "camera position in --vehicle)."),
    vehicle: str = typer.Option("av4ev-gokart", "--vehicle", help="Vehicle file for the default reference offset."),
    intrinsics: str = typer.Option(None, "--intrinsics", metavar="FX,FY,CX,CY",
                                   help="Lens intrinsics at the image size, px (with --distortion)."),
    distortion: str = typer.Option(None, "--distortion", metavar="K1,K2,P1,P2[,K3...]",
                                   help="OpenCV distortion coefficients; image points stay raw pixels and are "
                                        "undistorted before the fit."),
    max_range: float = typer.Option(20.0, "--max-range", metavar="M", help="Scan range, metres."),
    name: str = typer.Option(None, "--name", help="Calibration name (default: the output file's stem)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="Calibration YAML to write (a missing calibrations/ folder is made)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing -o or --preview file."),
    preview: Path = typer.Option(None, "--preview", metavar="OUT.png", dir_okay=False,
                                 help="Write the BEV with a metric grid beside the image with the ground grid "
                                      "(the suffix picks the format: .png, .jpg, ...)."),
    json_out: bool = JSON,
) -> None:
    """Fit the camera's bird's-eye-view homography from ground points (tape measure and cones) or a board.

    Examples:
      av4ev calibrate-bev cones.png --image-points "58,702 712,493 1092,493 1666,702"
        --ground-points "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4" -o calibrations/mykart.yaml --preview bev.png
      av4ev calibrate-bev board.png --checkerboard 7x5 --square 0.1 --board-origin 3.0,0.3 -o calibrations/mykart.yaml
    """
    import numpy as np

    from av4ev_cli.perception.bev_fit import BevLayout, calibration_from_fit, fit_source, fit_summary, write_files
    from av4ev_cli.perception.homography import fit_homography

    env = get_env()
    positive(resolution, "--resolution")
    positive(max_range, "--max-range")
    bw, bh = _bev_size(bev_size, resolution, max_range)
    use_board = _check_point_options(image, image_points, ground_points, checkerboard, square, board_origin)
    check_calibration_out(output, force, inputs=(image,))
    check_picture(preview, "--preview", force, inputs=(image,))
    if output is not None and preview is not None and Path(output).resolve() == Path(preview).resolve():
        raise InputError("-o and --preview name the same file", "--preview")
    frame, size = _frame_and_size(image, image_size)
    u0v0 = _vehicle_px(vehicle_px, bw, bh)
    layout = BevLayout((bw, bh), resolution, (u0v0[0], u0v0[1]), _reference_offset(reference_offset, vehicle),
                       max_range)
    lens = _lens(intrinsics, distortion)
    if use_board:
        assert frame is not None and board_origin is not None and square is not None
        img_pts, gnd_pts = _board_pairs(frame, image, checkerboard, square, board_origin)
    else:
        img_pts = np.asarray(parse.points(image_points, "--image-points", "U,V"), dtype=np.float64)
        gnd_pts = np.asarray(parse.points(ground_points, "--ground-points", "X,Y"), dtype=np.float64)
    with as_flags({"image_points": "--image-points" if not use_board else "--checkerboard",
                   "ground_points": "--ground-points" if not use_board else "--board-origin"}), \
            _board_hint(checkerboard if use_board else None):
        fit = fit_homography(img_pts, gnd_pts, size, layout.vehicle_px, resolution,
                             lens.camera_matrix() if lens else None, lens.distortion_array() if lens else None)
    source = fit_source(checkerboard if use_board else None, len(img_pts), fit.method, image)
    with as_flags(CALIBRATION_FIELDS):
        cal = calibration_from_fit(name or (output.stem if output is not None else "bev"), source, size, layout, fit,
                                   img_pts, gnd_pts, lens)
    write_files(cal, output, preview, frame, img_pts, gnd_pts)
    out = fit_summary(cal, fit, len(img_pts), output, preview)
    if json_out:
        env.print_json(out)
        return
    _print_fit(cal, fit, len(img_pts), output, preview)


# calibration fields -> the option that sets them (a value the file would refuse is the option's fault)
CALIBRATION_FIELDS = {"calibration": "--bev-size", "bev_size": "--bev-size", "max_range_m": "--max-range",
                      "resolution_m_per_px": "--resolution", "reference_offset_m": "--reference-offset",
                      "vehicle_px": "--vehicle-px", "name": "--name", "homography": "--image-points",
                      "intrinsics": "--intrinsics", "distortion": "--distortion"}


def _bev_size(bev_size: str, resolution: float, max_range: float) -> tuple[int, int]:
    """--bev-size WxH, refused (exit 2) with --max-range and --resolution when the BEV or a scan ray
    would be too large to build (the limits a calibration file has too)."""
    from av4ev_cli.perception.calibration import MAX_BEV_SIDE_PX, layout_problem

    size = parse.size(bev_size, "--bev-size", example="500x700", most=MAX_BEV_SIDE_PX)
    problem = layout_problem(size, resolution, max_range)
    if problem is not None:
        raise InputError(problem[1], "--bev-size" if problem[0] == "bev_size" else "--max-range, --resolution")
    return size


def _vehicle_px(vehicle_px: str | None, bw: int, bh: int) -> tuple[float, float]:
    """--vehicle-px U0,V0 (BEV pixels, within a few BEV sizes of it), default the bottom centre."""
    from av4ev_cli.perception.calibration import MAX_BEV_SIDE_PX

    if not vehicle_px:
        return float(bw // 2), float(bh - 1)
    u0, v0 = parse.pair(vehicle_px, "--vehicle-px", "U0,V0")
    if max(abs(u0), abs(v0)) > 4 * MAX_BEV_SIDE_PX:
        raise InputError(f"must be BEV pixels within ±{4 * MAX_BEV_SIDE_PX}, got {vehicle_px}", "--vehicle-px")
    return u0, v0


def _check_point_options(image: Path | None, image_points: str | None, ground_points: str | None,
                         checkerboard: str | None, square: float | None, board_origin: str | None) -> bool:
    """Whether the pairs come from a board (True) or from --image-points/--ground-points; InputError for
    both, neither, or a board without its image, square size or origin."""
    use_board = checkerboard is not None
    if use_board and (image_points or ground_points):
        raise InputError("give either --checkerboard or --image-points/--ground-points, not both", "--checkerboard")
    if not use_board and (image_points is None or ground_points is None):
        raise InputError("give --image-points and --ground-points (or --checkerboard with --square and "
                         "--board-origin)", "--image-points" if image_points is None else "--ground-points")
    if use_board:
        if image is None:
            raise InputError("--checkerboard needs the IMAGE the board is in", "IMAGE")
        if square is None or board_origin is None:
            raise InputError("--checkerboard needs --square M and --board-origin X,Y[,YAW]",
                             "--square" if square is None else "--board-origin")
        positive(square, "--square")
    return use_board


def _frame_and_size(image: Path | None, image_size: str | None) -> tuple[np.ndarray | None, tuple[int, int]]:
    """The IMAGE (None without one) and the frame size (width, height, px): the image's, which
    --image-size must match, or --image-size's."""
    from av4ev_cli.log.images import read_image

    frame = read_image(image) if image is not None else None
    if frame is not None:
        size = (frame.shape[1], frame.shape[0])
        if image_size is not None and parse.size(image_size, "--image-size") != size:
            raise InputError(f"says {image_size} but IMAGE is {size[0]}x{size[1]}; the image size contradicts",
                             "--image-size")
        return frame, size
    if image_size is not None:
        return None, parse.size(image_size, "--image-size")
    raise InputError("give the IMAGE (or --image-size WxH) so the fit knows the frame size", "IMAGE")


def _reference_offset(reference_offset: str | None, vehicle: str) -> tuple[float, float]:
    """--reference-offset X,Y, or the camera position in the --vehicle file (m from the rear-axle centre)."""
    if reference_offset is not None:
        from av4ev_cli.schema import MAX_MAGNITUDE

        xy = parse.pair(reference_offset, "--reference-offset")
        if max(abs(xy[0]), abs(xy[1])) > MAX_MAGNITUDE:
            raise InputError(f"must be metres within ±{MAX_MAGNITUDE:g}, got {reference_offset}", "--reference-offset")
        return xy
    from av4ev_cli.resources import open_vehicle

    cam = open_vehicle(vehicle, get_env().search("calibrations")).camera
    return (cam.x_m, cam.y_m)


def _lens(intrinsics: str | None, distortion: str | None) -> Lens | None:
    """--intrinsics FX,FY,CX,CY with --distortion K1,K2,P1,P2[,K3...] (both or neither)."""
    from av4ev_cli.perception.bev_fit import Lens

    if (intrinsics is None) != (distortion is None):
        raise InputError("give --intrinsics and --distortion together", "--intrinsics" if intrinsics is None
                         else "--distortion")
    if intrinsics is None or distortion is None:
        return None
    fx, fy, cx, cy = parse.numbers(intrinsics, "--intrinsics", "FX,FY,CX,CY", (4,))
    coeffs = parse.numbers(distortion, "--distortion", "K1,K2,P1,P2[,K3...]", (4, 5, 8, 12, 14))
    if fx <= 0 or fy <= 0:
        raise InputError("fx and fy must be > 0", "--intrinsics")
    return Lens(fx, fy, cx, cy, tuple(coeffs))


@contextlib.contextmanager
def _board_hint(checkerboard: str | None) -> Iterator[None]:
    """A board fit that is mirrored or turned: its COLSxROWS the wrong way round (or its yaw wrong)."""
    from av4ev_cli.perception.homography import Misoriented, parse_board

    try:
        yield
    except Misoriented as exc:
        if checkerboard is None:
            raise
        cols, rows = parse_board(checkerboard, "--checkerboard")
        o = exc.orientation
        turned = f"turns the ground {o.turn_deg:+.0f} deg" + (" and mirrors it" if o.mirrored else "")
        fix = (f"give --checkerboard {rows}x{cols}, or check --board-origin's yaw" if cols != rows
               else "check --board-origin's yaw")
        raise InputError(f"the board's axes run the other way in the image (the fit {turned}): COLS count the "
                         f"inner corners across the view, ROWS those away from the camera; {fix}",
                         "--checkerboard") from None


def _board_pairs(frame: np.ndarray, image: Path | None, checkerboard: str, square: float,
                 board_origin: str) -> tuple[np.ndarray, np.ndarray]:
    """(image px, ground m) of the inner corners of the --checkerboard found in the IMAGE."""
    from av4ev_cli.perception.homography import board_points, parse_board

    cols, rows = parse_board(checkerboard, "--checkerboard")
    org = parse.numbers(board_origin, "--board-origin", "X,Y[,YAW]", (2, 3))
    with as_flags({"image": str(image)}):
        return board_points(frame, cols, rows, square, org[0], org[1], org[2] if len(org) > 2 else 0.0)


def _print_fit(cal, fit, n_pairs: int, output: Path | None, preview: Path | None) -> None:
    """The fit, the horizon, the homography and what was written, on the terminal."""
    env = get_env()
    env.info(f"{fit.method} fit of {n_pairs} pairs ({int(fit.inliers.sum())} inliers): "
             f"RMS {fit.rms_px:.3f} px in the image, {fit.rms_m:.4f} m on the ground")
    hv = cal.horizon_v()
    if hv is not None:
        env.info(f"horizon at image row {hv:.0f} (of {cal.image_size[1]})")
    env.info("homography (image px -> BEV px):")
    for r in fit.homography:
        env.info("  " + "  ".join(f"{x: .6g}" for x in r))
    if output is None:
        env.info("no -o given: nothing written")
    for p in (output, preview):
        if p is not None:
            env.info(f"wrote {p}")
