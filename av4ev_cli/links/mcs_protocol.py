"""The serial link between the laptop and the main control system (MCS): one protocol, encode and decode.

USART at 115200 baud, 8N1, no terminator and no checksum (the AV4EV firmware):

* laptop -> MCS, 25 ASCII bytes: ``steer XXXXXX speed XXXXXX``; steer in degrees (steering-shaft
  angle), speed in m/s, each printed with 4 decimals and then cut to 6 characters (truncated, not
  rounded: ``-12.3456`` is sent as ``-12.34``).
* MCS -> laptop, 35 bytes: ``steer XXXXXX speed XXXXXX type info`` (measured values, ~20 Hz) or
  ``... type cmmd`` (the desired values echoed, 10 Hz); steer in radians, speed in m/s, 2 decimals.
  The firmware prints into a reused 6-byte buffer, so a short number leaves a NUL after it and
  stale characters of an earlier, longer number behind that (``0.12\\x004``).

The decoders take bytes as they come (any split), find frames by their fixed text and length,
and resynchronise on the next ``steer `` after garbage. They never raise on bad input; they count
what they skipped (:class:`LinkStats`). A digit changed into another digit cannot be detected (there
is no checksum); only values that do not parse, or fall outside the plausible range, are rejected.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Literal

from av4ev_cli.errors import InputError

BAUD = 115200
COMMAND_LEN = 25
REPORT_LEN = 35
FIELD_LEN = 6
_STEER = b"steer "
_SPEED = b" speed "
_TYPE = b" type "
# Offsets inside a frame: "steer " 0-5, value 6-11, " speed " 12-18, value 19-24, " type " 25-30, kind 31-34.
_V1, _V2, _KIND = slice(6, 12), slice(19, 25), slice(31, 35)
_NUMBER = re.compile(rb"[ \x00]*(-?\d+(?:\.\d*)?)")
ReportKind = Literal["info", "cmmd"]

# Plausible ranges: a value outside is treated as corruption (the kart's shaft clamps at 55 deg).
MAX_ABS_STEER_DEG = 90.0
MAX_ABS_STEER_RAD = math.radians(MAX_ABS_STEER_DEG)
MAX_ABS_SPEED_MPS = 50.0


@dataclass(frozen=True)
class Command:
    """Laptop -> MCS: steering-shaft angle in degrees (positive left) and desired speed in m/s."""

    steer_deg: float
    speed_mps: float


@dataclass(frozen=True)
class Report:
    """MCS -> laptop: ``info`` (measured) or ``cmmd`` (desired, echoed); steer in rad, speed in m/s."""

    steer_rad: float
    speed_mps: float
    kind: ReportKind


def _field(value: float, decimals: int, name: str) -> bytes:
    if not math.isfinite(value):
        raise InputError(f"must be a finite number, got {value}", name)
    text = f"{value:.{decimals}f}"[:FIELD_LEN]
    if "." not in text:
        raise InputError(f"{value} does not fit in {FIELD_LEN} characters", name)
    return text.encode("ascii")


def encode_command(steer_deg: float, speed_mps: float) -> bytes:
    """The 25 bytes the laptop sends: values with 4 decimals cut to 6 characters (``-0.5`` -> ``-0.500``)."""
    out = _STEER + _field(steer_deg, 4, "steer_deg") + _SPEED + _field(speed_mps, 4, "speed_mps")
    assert len(out) == COMMAND_LEN
    return out


class ReportEncoder:
    """The MCS side: prints reports into reused 6-byte buffers, as the firmware does.

    A number shorter than 6 characters is followed by a NUL; the bytes after that are what an
    earlier, longer number left there (``stale=True``, the firmware's behaviour) or NULs.
    """

    def __init__(self, stale: bool = True) -> None:
        self._stale = stale
        self._buf = {"steer": bytearray(FIELD_LEN), "speed": bytearray(FIELD_LEN)}

    def _put(self, key: str, value: float, name: str) -> bytes:
        text = _field(value, 2, name)
        buf = self._buf[key] if self._stale else bytearray(FIELD_LEN)
        buf[: len(text)] = text
        if len(text) < FIELD_LEN:
            buf[len(text)] = 0
        return bytes(buf)

    def encode(self, steer_rad: float, speed_mps: float, kind: ReportKind) -> bytes:
        """The 35 bytes of one report."""
        if kind not in ("info", "cmmd"):
            raise InputError(f"expected info or cmmd, got {kind!r}", "kind")
        out = (_STEER + self._put("steer", steer_rad, "steer_rad") + _SPEED + self._put("speed", speed_mps, "speed_mps")
               + _TYPE + kind.encode("ascii"))
        assert len(out) == REPORT_LEN
        return out


def encode_report(steer_rad: float, speed_mps: float, kind: ReportKind) -> bytes:
    """One report with NUL padding and no stale characters."""
    return ReportEncoder(stale=False).encode(steer_rad, speed_mps, kind)


def parse_field(raw: bytes) -> float | None:
    """The number at the start of a 6-byte field; None if there is none.

    The number fills the field or ends at a NUL (or space); what follows that is padding or stale
    characters and is ignored. ``0Z12`` is not read as 0: a number must end where the field or a
    NUL ends it.
    """
    m = _NUMBER.match(raw)
    if m is None or (m.end() < len(raw) and raw[m.end()] not in (0, 32)):
        return None
    try:
        v = float(m.group(1))
    except ValueError:
        return None
    return v if math.isfinite(v) else None


@dataclass
class LinkStats:
    """What a decoder has seen: good frames, rejected frames, bytes skipped while resynchronising."""

    frames: int = 0
    corrupt: int = 0  # frames that started with "steer " but did not parse or were implausible
    skipped_bytes: int = 0  # bytes thrown away looking for the next "steer "
    by_kind: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


class _Decoder:
    """Stream decoder for fixed-length frames that start with ``steer `` (see the subclasses)."""

    length = 0
    max_buffer = 4096

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._buf = bytearray()

    def _parse(self, frame: bytes) -> Command | Report | None:
        raise NotImplementedError

    def feed(self, data: bytes) -> list:
        """Add received bytes; return the frames completed by them. Never raises on any input."""
        self._buf += data
        out: list = []
        buf = self._buf
        while True:
            start = buf.find(_STEER)
            if start < 0:
                # keep a tail that may be the beginning of "steer "
                keep = next((k for k in range(min(len(_STEER) - 1, len(buf)), 0, -1) if _STEER.startswith(buf[-k:])), 0)
                self.stats.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                break
            if start:
                self.stats.skipped_bytes += start
                del buf[:start]
            if len(buf) < self.length:
                # a frame cut short by lost bytes shows a new "steer " before its end
                nxt = buf.find(_STEER, 1)
                if nxt > 0:
                    self.stats.corrupt += 1
                    self.stats.skipped_bytes += nxt
                    del buf[:nxt]
                    continue
                break
            frame = bytes(buf[: self.length])
            nxt = frame.find(_STEER, 1)
            if nxt > 0:  # truncated frame: resynchronise on the inner "steer "
                self.stats.corrupt += 1
                self.stats.skipped_bytes += nxt
                del buf[:nxt]
                continue
            parsed = self._parse(frame)
            if parsed is None:
                self.stats.corrupt += 1
                self.stats.skipped_bytes += 1
                del buf[:1]  # the next "steer " search resynchronises
                continue
            del buf[: self.length]
            self.stats.frames += 1
            kind = parsed.kind if isinstance(parsed, Report) else "command"
            self.stats.by_kind[kind] = self.stats.by_kind.get(kind, 0) + 1
            out.append(parsed)
        if len(buf) > self.max_buffer:  # cannot happen with the search above; a guard all the same
            self.stats.skipped_bytes += len(buf)
            buf.clear()
        return out


class CommandDecoder(_Decoder):
    """The MCS side of laptop -> MCS: yields :class:`Command`."""

    length = COMMAND_LEN

    def feed(self, data: bytes) -> list[Command]:
        return super().feed(data)

    def _parse(self, frame: bytes) -> Command | None:
        if frame[12:19] != _SPEED:
            return None
        steer, speed = parse_field(frame[_V1]), parse_field(frame[_V2])
        if steer is None or speed is None or abs(steer) > MAX_ABS_STEER_DEG or abs(speed) > MAX_ABS_SPEED_MPS:
            return None
        return Command(steer, speed)


class ReportDecoder(_Decoder):
    """The laptop side of MCS -> laptop: yields :class:`Report`."""

    length = REPORT_LEN

    def feed(self, data: bytes) -> list[Report]:
        return super().feed(data)

    def _parse(self, frame: bytes) -> Report | None:
        if frame[12:19] != _SPEED or frame[25:31] != _TYPE:
            return None
        kind = frame[_KIND]
        if kind not in (b"info", b"cmmd"):
            return None
        steer, speed = parse_field(frame[_V1]), parse_field(frame[_V2])
        if steer is None or speed is None or abs(steer) > MAX_ABS_STEER_RAD or abs(speed) > MAX_ABS_SPEED_MPS:
            return None
        return Report(steer, speed, "info" if kind == b"info" else "cmmd")
