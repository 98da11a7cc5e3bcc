"""A FIFO (or a device) given as an input is refused at once, in one line, exit 2 (issue 22, item 17):
every input goes through files.read_input_bytes, which opens without blocking and checks what it opened.

Each command runs in-process in a thread with a FIFO nobody writes; it must answer within the timeout.
A command that hung would block in open() or read(): the test then opens the FIFO for writing to let
it go, and fails."""

from __future__ import annotations

import os
import socket
import threading
from pathlib import Path

import pytest
from conftest import run_cli

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.files import read_input_bytes, read_input_text

TIMEOUT_S = 60.0  # a command starts (imports, numpy, OpenCV) in well under this on a busy machine


def _run_with_timeout(args: list[str], cwd: Path, fifo: Path):
    box: dict = {}

    def target() -> None:
        box["result"] = run_cli(args, cwd=cwd)

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(TIMEOUT_S)
    if t.is_alive():
        fd = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)  # a writer: the blocked open/read returns
        os.close(fd)
        t.join(10)
        pytest.fail(f"av4ev {' '.join(args)} hung on the FIFO {fifo}")
    return box["result"]


COMMANDS = {  # name -> the command line, with {fifo} where the FIFO goes
    "drive --raceline": ["drive", "--mode", "pursuit", "--laps", "1", "--raceline", "{fifo}"],
    "drive --config": ["drive", "--mode", "pursuit", "--laps", "1", "--config", "{fifo}"],
    "track import --tum": ["track", "import", "--tum", "{fifo}", "-o", "tracks/x.yaml"],
    "track import --left": ["track", "import", "--left", "{fifo}", "--right", "{fifo_csv}", "-o", "tracks/x.yaml"],
    "track import --waypoints": ["track", "import", "--waypoints", "{fifo}", "--half-width", "2", "-o", "x.yaml"],
    "perceive": ["perceive", "{fifo}"],
    "tune-grass": ["tune-grass", "{fifo}"],
    "tune-grass --masks": ["tune-grass", "{frame}", "--masks", "{masks}"],
    "raceline compare (line)": ["raceline", "compare", "purdue-gp", "{fifo}"],
    "raceline compare (TUM track)": ["raceline", "compare", "{fifo_csv}", "{fifo}"],
    "calibrate-bev": ["calibrate-bev", "{fifo}", "--image-points", "58,702 712,493 1092,493 1666,702",
                      "--ground-points", "3.048,2.6 12.192,2.6 12.192,-2.4 3.048,-2.4"],
    "record-waypoints --nmea-file": ["record-waypoints", "--nmea-file", "{fifo}", "-o", "t.yaml"],
    "optimize-raceline (TUM track)": ["optimize-raceline", "{fifo_csv}", "-o", "l.csv"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_a_fifo_input_is_refused_at_once(tmp_path, name):
    import cv2
    import numpy as np

    fifo, fifo_csv = tmp_path / "in.fifo", tmp_path / "track.csv"
    os.mkfifo(fifo)
    os.mkfifo(fifo_csv)
    frame = tmp_path / "frame.png"
    frame.write_bytes(cv2.imencode(".png", np.zeros((360, 640, 3), np.uint8))[1].tobytes())
    masks = tmp_path / "masks"
    masks.mkdir()
    os.mkfifo(masks / "frame.png")  # the mask of frame.png
    args = [a.format(fifo=fifo, fifo_csv=fifo_csv, frame=frame, masks=masks) for a in COMMANDS[name]]
    r = _run_with_timeout(args, tmp_path, fifo)
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1, r.err
    assert "is a FIFO (named pipe), expected" in lines[0] and "(a regular file)" in lines[0], lines[0]


def test_the_reader_names_what_it_was_given(tmp_path):
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"is a FIFO \(named pipe\), expected a YAML file \(a regular file\)"):
        read_input_text(fifo, "a YAML file")
    with pytest.raises(InputError, match="is a device, expected an NMEA capture"):
        read_input_bytes("/dev/null", "an NMEA capture")
    with pytest.raises(InputError, match="is a folder"):
        read_input_bytes(tmp_path, "a file")
    with pytest.raises(InputError, match="file not found"):
        read_input_bytes(tmp_path / "missing", "a file")
    sock_path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(sock_path))
        with pytest.raises(InputError):  # a socket cannot even be opened as a file
            read_input_bytes(sock_path, "a file")
    link = tmp_path / "link"
    link.symlink_to(fifo)
    with pytest.raises(InputError, match="is a FIFO"):  # through a link too
        read_input_bytes(link, "a file")
    ok = tmp_path / "ok.txt"
    ok.write_text("x")
    assert read_input_text(ok, "a text file") == "x"


def test_an_image_is_read_through_the_same_reader(tmp_path):
    from av4ev_cli.log.images import MAX_IMAGE_BYTES, read_image

    fifo = tmp_path / "f.png"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="is a FIFO"):
        read_image(fifo)
    big = tmp_path / "big.png"
    with open(big, "wb") as fh:
        fh.truncate(MAX_IMAGE_BYTES + 1)
    with pytest.raises(InputError, match="larger than"):
        read_image(big)
