"""The one set of number-text parsers (av4ev_cli.parse) and every option that uses it: garbage,
NaN and infinity are one line naming the option, exit 2."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from av4ev_cli import parse
from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.geo import parse_origin, parse_xy
from av4ev_cli.perception.homography import parse_board
from av4ev_cli.perception.tune import parse_range

PKG = Path(__file__).resolve().parents[2] / "av4ev_cli"
IMG_PTS = "58,702 712,493 1092,493 1666,702"
GND_PTS = "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4"
BAD_NUMBERS = ["nan,1", "1,inf", "-inf,0", "1e999,0", "NaN,NaN", "a,b", "1,", ",", "", "1;2", "0x10,1", "1,2,3"]


def _one_line(r) -> str:
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in r.err, r.err
    return lines[0]


# --- the parsers ---------------------------------------------------------------------
def test_numbers_take_the_counts_asked_for():
    assert parse.numbers(" 1.5 , -2 ", "w", "X,Y") == (1.5, -2.0)
    assert parse.numbers("1,2,3", "w", "X,Y[,YAW]", (2, 3)) == (1.0, 2.0, 3.0)
    assert parse.numbers("-30:80:0.5", "w", "A:B:STEP", (2, 3), sep=":") == (-30.0, 80.0, 0.5)
    assert parse.pair("3,4", "w") == (3.0, 4.0)
    with pytest.raises(InputError) as e:
        parse.numbers("1,2,3", "--distortion", "K1,K2,P1,P2[,K3...]", (4, 5, 8))
    assert str(e.value) == "--distortion: expected K1,K2,P1,P2[,K3...] (4, 5 or 8 numbers), got '1,2,3'"


@pytest.mark.parametrize("text", BAD_NUMBERS)
def test_pair_refuses_garbage_nan_and_inf_naming_where(text):
    with pytest.raises(InputError) as e:
        parse.pair(text, "--where", "X,Y")
    msg = str(e.value)
    assert msg.startswith("--where: expected X,Y (") and "\n" not in msg and repr(text) in msg


def test_points():
    assert parse.points("1,2 3.5,-4;5,6", "w") == [(1.0, 2.0), (3.5, -4.0), (5.0, 6.0)]
    for bad, said in (("", "no points given"), ("1,2 1,2,3", "point 2: expected"), ("1,2 nan,1", "finite"),
                      ("a,b", "point 1")):
        with pytest.raises(InputError, match=said) as e:
            parse.points(bad, "--image-points", "U,V")
        assert e.value.where == "--image-points"


@pytest.mark.parametrize("text, ok", [("640x360", (640, 360)), (" 640X360 ", (640, 360)), ("1x20000", (1, 20000)),
                                      ("0x5", None), ("5x-1", None), ("20001x5", None), ("axb", None), ("640", None),
                                      ("1.5x2", None), ("640x360x3", None), ("nanxnan", None), ("9" * 5000 + "x1", None),
                                      ("", None)])
def test_size(text, ok):
    if ok is not None:
        assert parse.size(text, "--size") == ok
        return
    with pytest.raises(InputError) as e:
        parse.size(text, "--size")
    assert str(e.value).startswith("--size: expected WIDTHxHEIGHT in pixels") and "\n" not in str(e.value)


def test_the_core_parsers_are_the_same_parser():
    """geo, homography and tune word their texts through av4ev_cli.parse, so each says the same things."""
    assert parse_origin("40.4,-86.9,170").alt_m == 170.0 and parse_xy("1,2", "start") == (1.0, 2.0)
    assert parse_board("7x5") == (7, 5) and list(parse_range("0:2", "r")) == [0.0, 1.0, 2.0]
    for call, where in ((lambda: parse_origin("nan,1", "--origin"), "--origin"),
                        (lambda: parse_xy("1,inf", "--start"), "--start"),
                        (lambda: parse_board("1x5", "--checkerboard"), "--checkerboard"),
                        (lambda: parse_board("999x5", "--checkerboard"), "--checkerboard"),
                        (lambda: parse_range("nan:1", "--range"), "--range"),
                        (lambda: parse_range("-1e308:1e308:1e-300", "--range"), "--range")):
        with pytest.raises(InputError) as e:
            call()
        assert e.value.where == where


def test_no_other_module_splits_number_pairs_itself():
    """The command modules and perception hold no parser of their own: no ``float(...)`` over a ``split``."""
    own = [PKG / "cli" / n for n in ("calibrate_cmd.py", "perceive_cmd.py", "tune_cmd.py", "bench_cmd.py",
                                     "options.py", "raceline_cmd.py")] + sorted((PKG / "perception").glob("*.py"))
    for path in own:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "split":
                raise AssertionError(f"{path.name}:{node.lineno} splits text itself; use av4ev_cli.parse")
    for path in (PKG / "cli" / "perceive_cmd.py", PKG / "cli" / "calibrate_cmd.py"):
        names = {n.name for n in ast.walk(ast.parse(path.read_text())) if isinstance(n, ast.FunctionDef)}
        assert not names & {"parse_size", "_pair"}, path


# --- every option that takes such a text ---------------------------------------------
CAL = ["calibrate-bev", "--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS]


@pytest.mark.parametrize("args, option", [
    (CAL + ["--vehicle-px", "{bad}"], "--vehicle-px"),
    (CAL + ["--reference-offset", "{bad}"], "--reference-offset"),
    (CAL + ["--intrinsics", "{bad}", "--distortion", "0,0,0,0"], "--intrinsics"),
    (CAL + ["--intrinsics", "1000,1000,960,540", "--distortion", "{bad}"], "--distortion"),
    (["calibrate-bev", "--image-size", "1920x1080", "--image-points", "{bad} " + IMG_PTS, "--ground-points",
      GND_PTS], "--image-points"),
    (["calibrate-bev", "--image-size", "1920x1080", "--image-points", IMG_PTS, "--ground-points",
      GND_PTS + " {bad}"], "--ground-points"),
    (["calibrate-bev", "--image-size", "{bad}x1080", "--image-points", IMG_PTS, "--ground-points", GND_PTS],
     "--image-size"),
    (CAL + ["--bev-size", "500x{bad}"], "--bev-size"),
    (["bench", "perception", "--size", "{bad}x360", "--frames", "1"], "--size"),
    (["tune-grass", "nothing.png", "--range", "{bad}:5"], "--range"),
    (["track", "import", "--tum", "t.csv", "--origin", "{bad}", "-o", "x.yaml"], "--origin"),
])
@pytest.mark.parametrize("bad", ["nan", "inf", "junk"])
def test_options_refuse_nan_inf_and_garbage_in_one_line(cli, args, option, bad):
    r = cli(*[a.replace("{bad}", bad) for a in args])
    line = _one_line(r)
    assert line.startswith(f"error: {option}"), line


def test_board_options(cli, tmp_path):
    import cv2
    import numpy as np

    img = tmp_path / "board.png"
    img.write_bytes(cv2.imencode(".png", np.zeros((90, 160, 3), np.uint8))[1].tobytes())
    base = ["calibrate-bev", img, "--square", "0.1"]
    for extra, option in ((["--checkerboard", "7x5", "--board-origin", "nan,0"], "--board-origin"),
                          (["--checkerboard", "7x5", "--board-origin", "1,2,3,4"], "--board-origin"),
                          (["--checkerboard", "1x5", "--board-origin", "3,0"], "--checkerboard"),
                          (["--checkerboard", "7xinf", "--board-origin", "3,0"], "--checkerboard")):
        assert _one_line(cli(*base, *extra)).startswith(f"error: {option}")
