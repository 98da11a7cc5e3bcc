"""A mirrored or turned fit is refused (issue 22, item 13): left and right ground points swapped, points
given as Y,X, and ``--checkerboard 5x7`` on a 7x5 board, with the shipped calibration and a rendered board."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from _scenes import calibration, textures

from av4ev_cli.errors import ExitStatus
from av4ev_cli.perception.homography import Misoriented, board_points, fit_homography, orientation
from av4ev_cli.perception.render import Scene, render

sys.path.insert(0, str(Path(__file__).resolve().parent))

SIZE = (1920, 1080)
BEV = ((250.0, 699.0), 0.04)


def _shipped_pairs() -> tuple[np.ndarray, np.ndarray]:
    cal = calibration()
    return np.asarray(cal.image_points, float), np.asarray(cal.ground_points, float)


def _one_line(r) -> str:
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and lines[0].startswith("error:"), r.err
    return lines[0]


def test_the_shipped_calibration_is_a_forward_camera():
    img, gnd = _shipped_pairs()
    o = orientation(calibration().H, img, SIZE, *BEV)
    assert o.ok and not o.mirrored and abs(o.turn_deg) < 5.0


def test_left_and_right_ground_points_swapped_are_refused_as_mirrored():
    img, gnd = _shipped_pairs()  # 58,702 / 712,493 / 1092,493 / 1666,702 -> left near, left far, right far, right near
    swapped = gnd[[3, 2, 1, 0]]  # each image point paired with the ground point on the other side
    with pytest.raises(Misoriented) as exc:
        fit_homography(img, swapped, SIZE, *BEV)
    assert exc.value.orientation.mirrored and abs(exc.value.orientation.turn_deg) < 45.0
    assert exc.value.where == "ground_points" and "swap the left and right ground points" in exc.value.detail
    with pytest.raises(Misoriented):
        fit_homography(img, gnd * [1.0, -1.0], SIZE, *BEV)  # y to the right: the same mirror


def test_ground_points_given_as_y_x_are_refused():
    cal = calibration()
    gnd = np.array([[4.0, 0.5], [8.0, 0.5], [8.0, 2.0], [4.0, 2.0]])  # ahead and to the left: x, y > 0 both
    img = cal.bev_to_image(cal.ground_to_bev(gnd))[0]
    assert fit_homography(img, gnd, SIZE, *BEV).rms_px < 1e-3  # float32 in getPerspectiveTransform
    with pytest.raises(Misoriented, match="read as Y,X") as exc:
        fit_homography(img, gnd[:, ::-1], SIZE, *BEV)
    assert exc.value.orientation.mirrored


def test_calibrate_bev_with_swapped_points_exits_2_saying_what_to_swap(cli, tmp_path):
    img, gnd = _shipped_pairs()
    swapped = gnd[[3, 2, 1, 0]]
    out = tmp_path / "mirror.yaml"
    r = cli("calibrate-bev", "--image-size", "1920x1080",
            "--image-points", " ".join(f"{u:g},{v:g}" for u, v in img),
            "--ground-points", " ".join(f"{x:g},{y:g}" for x, y in swapped), "-o", out)
    line = _one_line(r)
    assert line.startswith("error: --ground-points: the fit is mirrored") and "swap" in line
    assert not out.exists()


@pytest.fixture(scope="module")
def board_png(shared_data, tmp_path_factory):
    import cv2

    grass, asphalt = textures(shared_data)
    frame, _ = render(calibration(), 1280, 720, grass, asphalt, Scene(seed=5, board=(7, 5, 0.15, 2.6, 0.45, 0.0)),
                      supersample=2)
    path = tmp_path_factory.mktemp("board") / "board.png"
    path.write_bytes(cv2.imencode(".png", frame)[1].tobytes())
    return path, frame


def test_a_7x5_board_taken_as_5x7_is_found_but_its_fit_is_turned(board_png):
    _, frame = board_png
    img, gnd = board_points(frame, 5, 7, 0.15, 2.6, 0.45)  # OpenCV finds the board turned
    with pytest.raises(Misoriented) as exc:
        fit_homography(img, gnd, (1280, 720), *BEV)
    assert abs(abs(exc.value.orientation.turn_deg) - 90.0) < 10.0


@pytest.mark.parametrize("board,yaw,ok", [("7x5", "0", True), ("5x7", "0", False), ("5x7", "12", False)])
def test_calibrate_bev_refuses_a_board_given_the_wrong_way_round(cli, tmp_path, board_png, board, yaw, ok):
    path, _ = board_png
    out = tmp_path / "board.yaml"
    r = cli("calibrate-bev", path, "--checkerboard", board, "--square", "0.15", "--board-origin", f"2.6,0.45,{yaw}",
            "-o", out)
    if ok:
        assert r.code == ExitStatus.OK and out.exists(), r.err
        return
    line = _one_line(r)
    assert line.startswith("error: --checkerboard: the board's axes run the other way")
    assert "give --checkerboard 7x5" in line and not out.exists()
