"""The emulated GNSS receiver's input: RTCM 3 corrections the laptop writes to its pty.

A thread reads the pty's master end (``select`` with a timeout, so :meth:`RtcmInput.close` stops
it within ``poll_s``) and frames the bytes with the project's one RTCM framing
(:mod:`av4ev_cli.gnss.rtcm`), which counts good and bad-CRC frames, message types and the time of
the last good frame. Here only the bytes received and the reference station id (from 1005/1006)
are added. When no one has the laptop side open a read fails with EIO: that is not an error, the
thread waits and reads again.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import threading
from dataclasses import dataclass, field, replace

from av4ev_cli.gnss import rtcm

POLL_S = 0.05


@dataclass
class RtcmInStats:
    """What the receiver has heard on its input: the bytes, the framer's counts (times are
    ``time.monotonic()`` seconds) and the station id of the last 1005/1006 pyrtcm decoded."""

    bytes_in: int = 0
    framing: rtcm.FramingStats = field(default_factory=rtcm.FramingStats)
    station_id: int | None = None


class _PtyStream(rtcm.ChunkedStream):
    """Blocking ``read(n)`` on the pty master, checking ``stop`` every ``poll_s``."""

    def __init__(self, fd: int, stop: threading.Event, poll_s: float, counted: RtcmInput) -> None:
        super().__init__(stop)
        self.fd, self.poll_s, self.counted = fd, poll_s, counted

    def _chunk(self) -> bytes:
        try:
            ready, _, _ = select.select([self.fd], [], [], self.poll_s)
        except (OSError, ValueError):  # the fd was closed under us
            raise rtcm.StreamStopped() from None
        if not ready:
            return b""
        try:
            data = os.read(self.fd, 65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise rtcm.StreamStopped() from None
            data = b""  # the laptop side is closed: wait for the next client
        if not data:
            self.stop.wait(self.poll_s)
            return b""
        self.counted._received(len(data))
        return data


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
            return replace(self._stats, framing=self._stats.framing.copy())

    def _received(self, n: int) -> None:
        with self._lock:
            self._stats.bytes_in += n

    def _run(self) -> None:
        framer = rtcm.RtcmFramer(_PtyStream(self.fd, self._stop, self.poll_s, self), stats=self._stats.framing,
                                 lock=self._lock)
        with contextlib.suppress(rtcm.StreamStopped):
            while not self._stop.is_set():
                frame = framer.read()
                if frame is None:  # the stream never ends: a pty read of b"" waits instead
                    continue
                sid = rtcm.station_id(frame)
                if sid is not None:
                    with self._lock:
                        self._stats.station_id = sid
