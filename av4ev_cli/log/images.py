"""Camera frames from image files, folders, globs and MCAP logs (``foxglove.CompressedImage``).

Every frame comes out as a BGR uint8 array with a name (the file, or ``LOG.mcap#TOPIC@NS``).
Bad input raises :class:`InputError` naming the file: empty, truncated (a JPEG without its end
marker, a PNG without IEND), not an image, or an MCAP log without a CompressedImage channel.
"""

from __future__ import annotations

import glob
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from av4ev_cli.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
MAX_IMAGE_BYTES = 200 * 1024 * 1024
COMPRESSED_IMAGE = "foxglove.CompressedImage"


@dataclass
class Frame:
    """One camera frame: where it came from and its pixels (BGR uint8)."""

    name: str
    image: np.ndarray


def decode_image(data: bytes, where: str) -> np.ndarray:
    """Decode PNG/JPEG/... bytes to BGR uint8; InputError if empty, truncated or not an image."""
    import cv2

    if not data:
        raise InputError("is empty, expected an image (PNG or JPEG)", where)
    if data[:3] == b"\xff\xd8\xff" and b"\xff\xd9" not in data[-64:]:
        raise InputError("JPEG is truncated (no end-of-image marker)", where)
    if data[:8] == b"\x89PNG\r\n\x1a\n" and b"IEND" not in data[-16:]:
        raise InputError("PNG is truncated (no IEND chunk)", where)
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None or img.size == 0:
        raise InputError("is not an image OpenCV can read (expected PNG or JPEG)", where)
    if img.dtype != np.uint8:
        img = cv2.convertScaleAbs(img)
    return img


def read_image(path: Path) -> np.ndarray:
    """An image file as BGR uint8, read through the one input reader (files.read_input_bytes: a FIFO, a
    device, a folder, a file over MAX_IMAGE_BYTES are refused in one line)."""
    from av4ev_cli.files import read_input_bytes

    return decode_image(read_input_bytes(path, "an image file", MAX_IMAGE_BYTES), str(path))


def read_mask(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A ground-truth mask (PNG, nonzero = grass) as bool of ``shape`` (rows, cols)."""
    import cv2

    img = read_image(path)
    if img.shape[:2] != shape:
        raise InputError(f"mask is {img.shape[1]}x{img.shape[0]}, its image is {shape[1]}x{shape[0]}", str(path))
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) > 0


def mcap_frames(path: Path, topic: str | None = None) -> Iterator[Frame]:
    """The ``foxglove.CompressedImage`` messages of an MCAP log, decoded, in log order.

    Only CompressedImage channels are decoded (protobuf as ``av4ev drive`` writes them, or JSON
    with base64 data), so a log's JSON and other typed channels are no obstacle. A log cut short
    is read up to the damage; InputError when it holds no frame at all.
    """
    from av4ev_cli.log.mcap_read import Decoders, Tail, messages, one_line, open_log

    where = str(path)
    tail = Tail()
    found = False
    with open_log(path, where) as f:
        decoders = Decoders()
        for schema, channel, message in messages(f, accept=lambda sc, ch: sc is not None and sc.name == COMPRESSED_IMAGE,
                                                 topics=[topic] if topic else None, tail=tail):
            name = f"{path.name}#{channel.topic}@{message.log_time}"
            try:
                decoded = decoders.decode(schema, channel, message.data)
                data = _image_bytes(decoded)
            except Exception as exc:  # noqa: BLE001 - protobuf/JSON decode errors: a bad message, one line
                raise InputError(f"not a readable CompressedImage message ({one_line(exc)})", name) from None
            found = True
            yield Frame(name, decode_image(data, name))
    if not found:
        if tail.error:
            raise InputError(f"not a readable MCAP log ({tail.error})", where)
        raise InputError(f"no {COMPRESSED_IMAGE} messages" + (f" on topic {topic}" if topic else ""), where)


def _image_bytes(decoded: object) -> bytes:
    """The image bytes of a decoded CompressedImage: protobuf ``data`` bytes, or JSON base64 text."""
    data = decoded.get("data") if isinstance(decoded, dict) else getattr(decoded, "data", None)
    if isinstance(data, str):
        import base64

        return base64.b64decode(data, validate=True)
    if not isinstance(data, (bytes, bytearray)):
        raise ValueError("no image data")
    return bytes(data)


def expand_inputs(specs: list[str]) -> list[Path]:
    """Files, folders (their images, sorted) and globs -> paths; InputError if one gives nothing."""
    out: list[Path] = []
    for spec in specs:
        p = Path(spec).expanduser()
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES + (".mcap",) and f.is_file())
            if not found:
                raise InputError("folder has no images (.png, .jpg, ...) or .mcap logs", spec)
            out += found
        elif p.exists():
            out.append(p)
        elif any(c in spec for c in "*?["):
            hits = sorted(Path(h) for h in glob.glob(spec))
            if not hits:
                raise InputError("pattern matches no file", spec)
            out += hits
        else:
            raise InputError("file not found", spec)
    return out


def frames(specs: list[str], topic: str | None = None) -> Iterator[Frame]:
    """Every frame of the inputs: images are read one by one, MCAP logs message by message."""
    for p in expand_inputs(specs):
        if p.suffix.lower() == ".mcap":
            yield from mcap_frames(p, topic)
        else:
            yield Frame(str(p), read_image(p))
