"""The emulated GNSS receiver's input: RTCM 3 corrections the laptop writes to its pty.

A thread reads the pty's master end (``select`` with a timeout, so :meth:`RtcmInput.close` stops
it within ``poll_s``), frames the bytes with the project's one RTCM framing
(:mod:`av4ev_cli.gnss.rtcm`) and counts good frames, bad-CRC frames, message types, the time of
the last good frame and the reference station id (from 1005/1006). When no one has the laptop side
open a read fails with EIO: that is not an error, the thread waits and reads again.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
import time
from collections import Counter
from dataclasses import dataclass, field, replace

from av4ev_cli.gnss import rtcm

POLL_S = 0.05


@dataclass
class RtcmInStats:
    """What the receiver has heard on its input; times are ``time.monotonic()`` seconds."""

    bytes_in: int = 0
    frames: int = 0  # good CRC
    bad_crc_frames: int = 0
    framing_errors: int = 0
    dropped_bytes: int = 0  # bytes not in a good frame (noise, bad frames)
    by_type: Counter[str] = field(default_factory=Counter)
    last_frame_mono: float | None = None  # the last good frame
    station_id: int | None = None  # from the last 1005/1006 pyrtcm decoded


class _Stop(Exception):
    """Raised inside the framer's read when the input closes (pyrtcm does not catch it)."""


class _PtyStream:
    """Blocking ``read(n)`` on the pty master, checking ``stop`` every ``poll_s``."""

    def __init__(self, fd: int, stop: threading.Event, poll_s: float, counted: RtcmInput) -> None:
        self.fd, self.stop, self.poll_s, self.counted = fd, stop, poll_s, counted
        self.buf = bytearray()

    def read(self, n: int) -> bytes:
        while len(self.buf) < n:
            if self.stop.is_set():
                raise _Stop()
            try:
                ready, _, _ = select.select([self.fd], [], [], self.poll_s)
            except (OSError, ValueError):  # the fd was closed under us
                raise _Stop() from None
            if not ready:
                continue
            try:
                data = os.read(self.fd, 65536)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError as exc:
                if exc.errno == errno.EIO:  # the laptop side is closed: wait for the next client
                    self.stop.wait(self.poll_s)
                    continue
                raise _Stop() from None
            if not data:
                self.stop.wait(self.poll_s)
                continue
            self.counted._received(len(data))
            self.buf += data
        out = bytes(self.buf[:n])
        del self.buf[:n]
        return out


class RtcmInput:
    """The reader thread on the GNSS pty's master ``fd``; ``start()``, ``snapshot()``, ``close()``.

    ``close()`` joins the thread; close the fd only after it.
    """

    def __init__(self, fd: int, poll_s: float = POLL_S) -> None:
        self.fd, self.poll_s = fd, poll_s
        self._stats = RtcmInStats()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="gnss-rtcm-in", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def snapshot(self) -> RtcmInStats:
        """A copy of the counters."""
        with self._lock:
            return replace(self._stats, by_type=Counter(self._stats.by_type))

    def _received(self, n: int) -> None:
        with self._lock:
            self._stats.bytes_in += n

    def _error(self, err: Exception) -> None:
        with self._lock:
            self._stats.framing_errors += 1

    def _run(self) -> None:
        framer = rtcm.RtcmFramer(_PtyStream(self.fd, self._stop, self.poll_s, self), on_error=self._error)
        with contextlib.suppress(_Stop):
            while not self._stop.is_set():
                frame = framer.read()
                if frame is None:  # the stream never ends: a pty read of b"" waits instead
                    continue
                sid = rtcm.station_id(frame)
                with self._lock:
                    st = self._stats
                    st.dropped_bytes += frame.skipped
                    if frame.crc_ok:
                        st.frames += 1
                        st.by_type[frame.msg_type or "?"] += 1
                        st.last_frame_mono = time.monotonic()
                        if sid is not None:
                            st.station_id = sid
                    else:
                        st.bad_crc_frames += 1
