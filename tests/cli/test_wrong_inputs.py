"""Issue 22, item 18 (the commands of tracks, perception and race lines): a negative --seed, a picture or
plot file whose suffix names another format, and one survey given for both edges of a track."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.errors import ExitStatus

REPO = Path(__file__).resolve().parents[2]
PAIRS = ("--image-size", "1920x1080", "--image-points", "58,702 712,493 1092,493 1666,702",
         "--ground-points", "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4")
JPEG, PNG = b"\xff\xd8\xff", b"\x89PNG\r\n\x1a\n"


def _one_line_exit_2(r) -> str:
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and lines[0].startswith("error:"), r.err
    assert "unexpected" not in lines[0]
    return lines[0]


def test_drive_refuses_a_negative_seed(cli):
    line = _one_line_exit_2(cli("drive", "--mode", "pursuit", "--seed", "-1", "--laps", "1"))
    assert "--seed" in line


@pytest.fixture
def frame_png(tmp_path) -> Path:
    import cv2

    p = tmp_path / "frame.png"
    img = np.full((360, 640, 3), (60, 140, 60), np.uint8)  # grass green
    img[200:, 220:420] = (90, 90, 90)  # a grey road ahead
    p.write_bytes(cv2.imencode(".png", img)[1].tobytes())
    return p


@pytest.mark.parametrize("name", ["x.txt", "x", "x.PNG.gz"])
def test_perceive_refuses_an_overlay_name_of_no_picture_format(cli, tmp_path, frame_png, name):
    line = _one_line_exit_2(cli("perceive", frame_png, "--overlay", tmp_path / name))
    assert "--overlay" in line and "picture file must end in .png, .jpg" in line
    assert not (tmp_path / name).exists()


@pytest.mark.parametrize("suffix,magic", [(".jpg", JPEG), (".jpeg", JPEG), (".png", PNG), (".PNG", PNG)])
def test_perceive_writes_the_format_its_overlay_name_says(cli, tmp_path, frame_png, suffix, magic):
    out = tmp_path / f"seen{suffix}"
    r = cli("perceive", frame_png, "--overlay", out)
    assert r.code == ExitStatus.OK, r.err
    assert out.read_bytes().startswith(magic)


def test_calibrate_bev_writes_a_jpeg_preview_and_refuses_another_suffix(cli, tmp_path):
    out = tmp_path / "same.jpg"
    r = cli("calibrate-bev", *PAIRS, "--preview", out)
    assert r.code == ExitStatus.OK and out.read_bytes().startswith(JPEG), r.err
    line = _one_line_exit_2(cli("calibrate-bev", *PAIRS, "--preview", tmp_path / "p.txt"))
    assert line.startswith(f"error: --preview {tmp_path / 'p.txt'}: picture file must end in")


def test_tune_grass_refuses_a_sheet_of_no_picture_format_before_any_work(cli, tmp_path, frame_png):
    line = _one_line_exit_2(cli("tune-grass", frame_png, "--sheet", tmp_path / "sheet.pdf"))
    assert "--sheet" in line and "picture file must end in" in line


def test_raceline_compare_plot_takes_png_svg_pdf_only(cli, tmp_path):
    line_csv = tmp_path / "line.csv"
    r = cli("optimize-raceline", "purdue-gp", "--method", "shortest", "-o", line_csv)
    assert r.code == ExitStatus.OK, r.err
    msg = _one_line_exit_2(cli("raceline", "compare", "purdue-gp", line_csv, "--plot", tmp_path / "p.jpg"))
    assert "--plot" in msg and "must end in .png, .svg or .pdf, got .jpg" in msg
    assert not (tmp_path / "p.jpg").exists()
    r = cli("raceline", "compare", "purdue-gp", line_csv, "--plot", tmp_path / "p.svg")
    assert r.code == ExitStatus.OK, r.err
    assert b"<svg" in (tmp_path / "p.svg").read_bytes()[:500]


def test_track_import_refuses_one_survey_for_both_edges(cli, tmp_path, shared_data):
    left = tmp_path / "L.csv"
    shutil.copy(shared_data / "purdue" / "boundary_left_rtk.csv", left)
    out = tmp_path / "tracks" / "x.yaml"
    line = _one_line_exit_2(cli("track", "import", "--left", left, "--right", left, "-o", out))
    assert "is the same file as the left edge" in line
    link = tmp_path / "link.csv"
    link.symlink_to(left)
    assert "is the same file" in _one_line_exit_2(cli("track", "import", "--left", left, "--right", link, "-o", out))
    rows = left.read_text().splitlines()
    reversed_copy = tmp_path / "R.csv"  # the same edge, listed the other way round
    reversed_copy.write_text("\n".join([rows[0], *rows[:0:-1]]) + "\n")
    line = _one_line_exit_2(cli("track", "import", "--left", left, "--right", reversed_copy, "-o", out))
    assert "is the same line as the left edge" in line and not out.exists()
    right = shared_data / "purdue" / "boundary_right_rtk.csv"
    r = cli("track", "import", "--left", left, "--right", right, "--origin", "40.437687525,-86.944410401,172.91",
            "--reverse", "-o", out)
    assert r.code == ExitStatus.OK, r.err
