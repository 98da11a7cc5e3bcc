"""The one RTCM 3 framing of the project, over pyrtcm: whole frames out of a byte stream, CRC checked.

:class:`RtcmFramer` reads a blocking ``read(n)`` stream (a file, a socket wrapper, a pty reader)
through pyrtcm's ``RTCMReader`` (metadata parse only: the message type) and checks each frame's
CRC-24Q with pyrtcm's ``calc_crc24q``. A frame with a good CRC is good even when pyrtcm cannot
decode its payload (the receiver can). It yields :class:`Frame` and counts into :class:`FramingStats`:
good and bad-CRC frames, frame starts pyrtcm rejected (e.g. length 0), the bytes that were not in a
good frame (noise between frames, bad frames) and when the last good frame came. That is the
project's one RTCM counter: the NTRIP client and the emulated receiver pass theirs in (and keep it
across reconnects). Nothing here parses RTCM by hand.

:class:`ChunkedStream` is the blocking ``read(n)`` both of them hand the framer (a socket, a pty):
they say how to get the next chunk, it buffers; :class:`StreamStopped` ends the framer's read.
"""

from __future__ import annotations

import contextlib
import re
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from dataclasses import dataclass, field, replace
from typing import Protocol

_META_TYPE = re.compile(r"<RTCM\((\d+)")
STATION_TYPES = frozenset({"1005", "1006"})  # reference station position: the station id (DF003)


class Readable(Protocol):
    def read(self, n: int, /) -> bytes: ...


@dataclass(frozen=True)
class Frame:
    """One frame: its bytes (preamble to CRC), its message type ("1005"; None if unknown), whether its
    CRC-24Q is good, and ``skipped``: the bytes this read consumed that are not in a good frame (the
    noise before it, plus the frame itself when its CRC is bad)."""

    raw: bytes
    msg_type: str | None
    crc_ok: bool
    skipped: int = 0


@dataclass
class FramingStats:
    """Counters over everything a framer has read."""

    bytes_read: int = 0
    good_frames: int = 0
    bad_crc_frames: int = 0
    framing_errors: int = 0  # frame starts pyrtcm rejected (bad length, a stream cut inside a frame)
    dropped_bytes: int = 0  # bytes read that are not in a good frame
    by_type: Counter[str] = field(default_factory=Counter)  # good frames by message type ("?" unknown)
    last_frame_mono: float | None = None  # time.monotonic() (s) when the last good frame was read

    def copy(self) -> FramingStats:
        """A copy that later counting does not change."""
        return replace(self, by_type=Counter(self.by_type))


class StreamStopped(Exception):
    """Raised inside the framer's read by the stream it reads: its reader stops or its input closed
    (pyrtcm does not catch it, so it ends :meth:`RtcmFramer.read`)."""


class ChunkedStream:
    """A blocking ``read(n)`` over chunks: :meth:`_chunk` gives the next bytes (``b""``: none yet, it is
    asked again) or raises :class:`StreamStopped`; it is not asked once ``stop`` is set."""

    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self.buf = bytearray()

    def _chunk(self) -> bytes:
        raise NotImplementedError

    def read(self, n: int) -> bytes:
        while len(self.buf) < n:
            if self.stop.is_set():
                raise StreamStopped()
            self.buf += self._chunk()
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out


class _Counting:
    """The stream pyrtcm reads, counting the bytes it takes."""

    def __init__(self, stream: Readable) -> None:
        self.stream = stream
        self.consumed = 0

    def read(self, n: int) -> bytes:
        data = self.stream.read(n)
        self.consumed += len(data)
        return data


class RtcmFramer:
    """Frames of an RTCM 3 byte stream; ``read()`` blocks for the next one (None at the end of the stream).

    Counts go into ``stats`` (a new :class:`FramingStats`, or the one given: it then keeps counting
    across framers), each update under ``lock`` when given (the one its readers take).
    ``on_error(exc)`` hears each framing error as it happens (also counted). Exceptions the stream
    raises (other than pyrtcm's own) pass through.
    """

    def __init__(self, stream: Readable, on_error: Callable[[Exception], None] | None = None,
                 stats: FramingStats | None = None, lock: AbstractContextManager[object] | None = None) -> None:
        from pyrtcm import RTCMReader
        from pyrtcm.rtcmtypes_core import ERR_LOG, PARSE_META

        self.stats = stats if stats is not None else FramingStats()
        self._lock: AbstractContextManager[object] = lock if lock is not None else contextlib.nullcontext()
        self._on_error = on_error
        self._src = _Counting(stream)
        self._reader = RTCMReader(self._src, quitonerror=ERR_LOG, errorhandler=self._error, parsed=PARSE_META)

    def _error(self, err: Exception) -> None:
        with self._lock:
            self.stats.framing_errors += 1
        if self._on_error is not None:
            self._on_error(err)

    def read(self) -> Frame | None:
        from pyrtcm.rtcmhelpers import calc_crc24q

        before = self._src.consumed
        raw, meta = self._reader.read()
        taken = self._src.consumed - before
        if raw is None:  # the end of the stream: what was read since the last frame is not in one
            with self._lock:
                self.stats.bytes_read += taken
                self.stats.dropped_bytes += taken
            return None
        ok = calc_crc24q(raw) == 0
        m = _META_TYPE.match(str(meta))
        kind = m.group(1) if m else None
        skipped = taken - (len(raw) if ok else 0)
        with self._lock:
            st = self.stats
            st.bytes_read += taken
            st.dropped_bytes += skipped
            if ok:
                st.good_frames += 1
                st.by_type[kind or "?"] += 1
                st.last_frame_mono = time.monotonic()
            else:
                st.bad_crc_frames += 1
        return Frame(raw, kind, ok, skipped)

    def __iter__(self) -> Iterator[Frame]:
        while (f := self.read()) is not None:
            yield f


def frames(stream: Readable, on_error: Callable[[Exception], None] | None = None) -> Iterator[Frame]:
    """Every frame of ``stream`` until its end (good and bad CRC; see :class:`RtcmFramer`)."""
    yield from RtcmFramer(stream, on_error)


def station_id(frame: Frame) -> int | None:
    """The reference station id (DF003) of a good 1005/1006 frame, as pyrtcm decodes it; else None."""
    if not frame.crc_ok or frame.msg_type not in STATION_TYPES:
        return None
    from pyrtcm import RTCMReader

    try:
        value = getattr(RTCMReader.parse(frame.raw), "DF003", None)
    except Exception:  # noqa: BLE001 - a payload pyrtcm cannot decode: no id
        return None
    return int(value) if isinstance(value, int) else None
