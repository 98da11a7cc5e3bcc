"""The camera link over a video file (cv2.VideoCapture, as the kart's camera is read): frames at the file's own
rate, stamped when grabbed, the end of the file, and a source that cannot be opened."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links.camera_link import CameraLink


def video(path: Path, n: int, fps: float = 30.0) -> Path:
    import cv2

    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (160, 90))
    assert w.isOpened()
    for i in range(n):
        w.write(np.full((90, 160, 3), 8 * i % 256, np.uint8))
    w.release()
    return path


def test_a_file_plays_at_its_own_rate_to_its_end(tmp_path):
    link = CameraLink(str(video(tmp_path / "v.avi", 15)))
    assert (link.width, link.height) == (160, 90) and link.is_file and link.period_s == pytest.approx(1 / 30)
    got: list[tuple[float, np.ndarray]] = []
    link.add_listener(lambda t, frame: got.append((t, frame)))
    t0 = time.monotonic()
    with link:
        end = time.monotonic() + 3.0
        while not link.ended and time.monotonic() < end:
            time.sleep(0.02)
    assert link.ended and not link.running
    assert len(got) == 15 and got[0][1].shape == (90, 160, 3)
    gaps = np.diff([t for t, _ in got])
    assert np.all(gaps > 0) and float(np.median(gaps)) == pytest.approx(1 / 30, abs=0.01)  # on a fixed schedule
    assert got[-1][0] - t0 >= 14 / 30 - 0.02
    st = link.stats()
    assert st.wire == "camera" and st.frames == 15 and st.bad_frames == 0 and st.last_error is None


def test_close_stops_a_long_file_early(tmp_path):
    link = CameraLink(str(video(tmp_path / "long.avi", 120)))
    link.start()
    time.sleep(0.2)
    t = time.monotonic()
    link.close()
    assert time.monotonic() - t < 0.5 and not link.running and not link.ended
    assert 3 <= link.stats().frames < 120


def test_a_source_that_does_not_open_names_the_camera(tmp_path):
    with pytest.raises(InputError) as e:
        CameraLink(str(tmp_path / "none.avi"))
    assert e.value.where == "camera" and "cannot open the camera" in str(e.value)
