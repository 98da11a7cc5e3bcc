"""Camera frames from image files, folders, globs, MCAP logs (``foxglove.CompressedImage``) and ROS 2
recordings (``sensor_msgs/msg/CompressedImage`` or raw ``Image``; rosbag2 folders, ``.db3``, MCAP).

Every frame comes out as a BGR uint8 array with a name (the file, or ``LOG.mcap#TOPIC@NS``).
Bad input raises :class:`InputError` naming the file: empty, truncated (a JPEG without its end
marker, a PNG without IEND), not an image, or a recording without an image topic.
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
RECORDING_SUFFIXES = (".mcap", ".db3")


def is_recording(path: Path) -> bool:
    """An MCAP log, a rosbag2 ``.db3`` or a rosbag2 folder (with its ``metadata.yaml``)."""
    return path.suffix.lower() in RECORDING_SUFFIXES or path.is_dir()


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


def recording_frames(path: Path, topic: str | None = None) -> Iterator[Frame]:
    """The camera frames of a recording, decoded, in log order: ``foxglove.CompressedImage`` of an MCAP log
    (protobuf as ``av4ev drive`` writes them, or JSON with base64 data), ``sensor_msgs/msg/CompressedImage``
    or raw ``sensor_msgs/msg/Image`` (CDR) of a ROS 2 bag or rosbag2 recording (folder or ``.db3``).

    ``topic``: ``/name`` or ``camera=/name`` (default: the original stack's ``/color/image``, else every image
    topic). Only the image topics are decoded. An MCAP log cut short is read up to the damage; InputError when
    it holds no frame at all, or when a topic is missing or of another type (its topics listed).
    """
    from av4ev_cli.log.mcap_read import one_line
    from av4ev_cli.log.recording import choose_all, open_recording, parse_topics

    where = str(path)
    overrides = parse_topics([topic], "camera", ("camera",)) if topic else {}
    found = False
    with open_recording(path, where, not_mcap="not a readable MCAP log (bad magic)") as rec:
        if not rec.topics and rec.damage:
            raise InputError(f"not a readable MCAP log ({rec.damage})", where)
        chosen = [t.name for t in choose_all(rec, "camera", overrides)]
        for m in rec.messages(chosen):
            name = f"{path.name}#{m.topic}@{m.log_time_ns}"
            try:
                data = image_of(m.type, m.decode())
            except Exception as exc:  # noqa: BLE001 - protobuf/CDR/JSON decode errors: a bad message, one line
                raise InputError(f"not a readable image message ({one_line(exc)})", name) from None
            found = True
            yield Frame(name, data if isinstance(data, np.ndarray) else decode_image(data, name))
        if not found:
            if rec.damage:
                raise InputError(f"not a readable MCAP log ({rec.damage})", where)
            raise InputError("no image messages on " + ", ".join(chosen), where)


RAW_ENCODINGS = {"bgr8": (3, None), "rgb8": (3, 4), "bgra8": (4, 0), "rgba8": (4, 2), "mono8": (1, 8)}


def image_of(msgtype: str, decoded: object) -> bytes | np.ndarray:
    """The picture of a decoded image message: compressed bytes (CompressedImage: protobuf or CDR bytes, JSON
    base64 text) or, for a raw ``sensor_msgs/msg/Image``, the BGR uint8 array (8-bit encodings only)."""
    if msgtype == "sensor_msgs/msg/Image":
        return _raw_image(decoded)
    data = decoded.get("data") if isinstance(decoded, dict) else getattr(decoded, "data", None)
    if isinstance(data, str):
        import base64

        return base64.b64decode(data, validate=True)
    if isinstance(data, np.ndarray):
        return data.tobytes()
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ValueError("no image data")
    return bytes(data)


def _raw_image(msg: object) -> np.ndarray:
    """A ``sensor_msgs/msg/Image`` (bgr8, rgb8, bgra8, rgba8, mono8; rows ``step`` bytes apart) as BGR uint8."""
    import cv2

    enc = str(getattr(msg, "encoding", "")).lower()
    if enc not in RAW_ENCODINGS:
        raise ValueError(f"raw image encoding {enc!r} (expected one of {', '.join(RAW_ENCODINGS)})")
    channels, code = RAW_ENCODINGS[enc]
    h, w, step = int(getattr(msg, "height", 0)), int(getattr(msg, "width", 0)), int(getattr(msg, "step", 0))
    data = np.asarray(getattr(msg, "data", b""), dtype=np.uint8).reshape(-1)
    if h <= 0 or w <= 0 or step < w * channels or data.size < step * h:
        raise ValueError(f"raw image of {w}x{h} {enc}, step {step}, holds {data.size} bytes")
    img = data[: step * h].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    return np.ascontiguousarray(img) if code is None else cv2.cvtColor(img, code)


def expand_inputs(specs: list[str]) -> list[Path]:
    """Files, folders (their images, sorted) and globs -> paths; InputError if one gives nothing."""
    out: list[Path] = []
    for spec in specs:
        p = Path(spec).expanduser()
        if p.is_dir() and (p / "metadata.yaml").is_file():  # a rosbag2 recording
            out.append(p)
        elif p.is_dir():
            found = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES + RECORDING_SUFFIXES
                           and f.is_file() or f.is_dir() and (f / "metadata.yaml").is_file())
            if not found:
                raise InputError("folder has no images (.png, .jpg, ...), .mcap logs or rosbag2 recordings", spec)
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
        if is_recording(p):
            yield from recording_frames(p, topic)
        else:
            yield Frame(str(p), read_image(p))
