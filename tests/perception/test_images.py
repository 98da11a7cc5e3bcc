"""Frames from image files and from MCAP logs written with the Foxglove SDK."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import write_mcap

from av4ev_cli.errors import InputError
from av4ev_cli.log.images import decode_image, expand_inputs, frames, read_image, recording_frames


def _png(img: np.ndarray) -> bytes:
    import cv2

    return cv2.imencode(".png", img)[1].tobytes()


def _jpg(img: np.ndarray) -> bytes:
    import cv2

    return cv2.imencode(".jpg", img)[1].tobytes()


IMG = (np.arange(36 * 64 * 3) % 251).astype(np.uint8).reshape(36, 64, 3)


def test_png_and_jpeg_decode():
    assert (decode_image(_png(IMG), "x") == IMG).all()
    assert decode_image(_jpg(IMG), "x").shape == IMG.shape


@pytest.mark.parametrize("data, msg", [
    (b"", "empty"),
    (_png(IMG)[:-30], "truncated"),
    (_jpg(IMG)[:-200], "truncated"),
    (bytes(range(256)) * 8, "not an image"),
])
def test_bad_image_bytes(data, msg):
    with pytest.raises(InputError, match=msg) as exc:
        decode_image(data, "frame.png")
    assert exc.value.where == "frame.png" and "\n" not in str(exc.value)


def test_read_image_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_image(tmp_path / "nope.png")
    with pytest.raises(InputError, match="folder"):
        read_image(tmp_path)


def test_folders_and_globs(tmp_path):
    for n in ("b.png", "a.jpg", "notes.txt"):
        (tmp_path / n).write_bytes(_png(IMG) if n.endswith(".png") else _jpg(IMG) if n.endswith(".jpg") else b"x")
    assert [p.name for p in expand_inputs([str(tmp_path)])] == ["a.jpg", "b.png"]
    assert [p.name for p in expand_inputs([str(tmp_path / "*.png")])] == ["b.png"]
    with pytest.raises(InputError, match="matches no file"):
        expand_inputs([str(tmp_path / "*.bmp")])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no images"):
        expand_inputs([str(empty)])


def test_mcap_compressed_images(tmp_path):
    log = tmp_path / "run.mcap"
    imgs = [IMG, 255 - IMG, IMG // 2]
    write_mcap(log, imgs)
    got = list(recording_frames(log))
    assert len(got) == 3 and all((g.image == i).all() for g, i in zip(got, imgs, strict=True))
    assert got[0].name == "run.mcap#/camera/image@1000000"
    assert len(list(frames([str(log), str(log)]))) == 6
    with pytest.raises(InputError, match="no foxglove.CompressedImage messages on topic /other"):
        list(recording_frames(log, "/other"))


def test_bad_mcap(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    with pytest.raises(InputError):
        list(recording_frames(bad))
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello")
    with pytest.raises(InputError) as exc:
        list(recording_frames(junk))
    assert str(junk) in str(exc.value)
