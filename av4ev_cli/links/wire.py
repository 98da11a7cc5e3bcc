"""The one shape of a reader of the kart's wires: a device, a thread, listeners and one statistics type.

A :class:`Wire` owns its device (its subclass opens it in the constructor, so a bad port is an
InputError naming the option before anything runs) and one daemon thread that reads it. What the
thread reads goes to every listener added with :meth:`Wire.add_listener`, called in the reader
thread with the time the item arrived (s, the wire's clock) and the item, as python-can's Notifier
hands frames to its listeners: a listener must be quick and must not block. A listener that
raises is counted (``listener_errors``) and the reader goes on; the device failing is counted too
(``last_error``), and reaches the listeners' ``on_error``.

Every wire keeps the same :class:`WireStats`: frames, bad frames, rate (frames/s over the last
:data:`RATE_WINDOW_S`), age of the last frame (s), the last error, errors, reconnects, and the
counters of its own wire (``counts``: bytes in, commands sent, timeouts, ...).

Life: construct (opens the device), ``start()`` (the thread), ``close()`` (stops the thread, then
closes the device; once only). A wire is also a context manager (start on enter, close on exit).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

T = TypeVar("T")
Listener = Callable[[float, T], None]
ErrorListener = Callable[[Exception], None]

RATE_WINDOW_S = 2.0  # the rate is counted over this much of the latest frames
MAX_TIMES = 8192  # frame times kept for the rate (far more than 2 s of any wire of the kart)


class WireError(Exception):
    """What a wire's error listeners hear when the failure is a message, not an exception (a GNSS source's
    "serial port ... lost" event)."""


@dataclass(frozen=True)
class WireStats:
    """What one wire has read since it was opened (a snapshot: later reading does not change it)."""

    wire: str  # "mcs", "gnss", "imu", "camera", "can"
    frames: int = 0  # items handed to the listeners
    bad_frames: int = 0  # what the wire threw away (corrupt frames, polls without an answer, error frames)
    rate_hz: float = 0.0  # frames per second over the last RATE_WINDOW_S
    age_s: float | None = None  # since the last frame; None before the first
    last_error: str | None = None  # the device failing, e.g. "SerialException: read failed"; None if never
    errors: int = 0
    reconnects: int = 0
    listener_errors: int = 0
    counts: dict[str, int] = field(default_factory=dict)  # the wire's own counters

    def as_json(self) -> dict[str, Any]:
        return {"wire": self.wire, "frames": self.frames, "bad_frames": self.bad_frames,
                "rate_hz": round(self.rate_hz, 2), "age_s": None if self.age_s is None else round(self.age_s, 3),
                "last_error": self.last_error, "errors": self.errors, "reconnects": self.reconnects,
                "listener_errors": self.listener_errors, "counts": dict(self.counts)}


def error_text(error: BaseException | str) -> str:
    """``Type: message`` of an exception (a message as it is), on one line: the first line of a library's text."""
    text = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    lines = text.strip().splitlines()
    return lines[0] if lines else text


class _Counters:
    """The mutable side of :class:`WireStats` (under the wire's lock)."""

    def __init__(self) -> None:
        self.frames = self.bad_frames = self.errors = self.reconnects = self.listener_errors = 0
        self.last_error: str | None = None
        self.times: deque[float] = deque(maxlen=MAX_TIMES)
        self.counts: dict[str, int] = {}


class Wire(Generic[T]):
    """A reader of one wire; subclasses open the device, read it in :meth:`_run` and close it in :meth:`_release`."""

    name = "wire"  # the thread's name and ``WireStats.wire``
    join_s = 1.0  # how long close() waits for the reader thread

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._listeners: tuple[tuple[Listener[T], ErrorListener | None], ...] = ()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._counters = _Counters()
        self._started_t: float | None = None
        self._closed = False
        self.crash: Exception | None = None  # what ended the reader thread, if anything did
        self._thread = threading.Thread(target=self._guard, name=self.name, daemon=True)

    # --- the users' side ----------------------------------------------------------------------
    def add_listener(self, on_item: Listener[T], on_error: ErrorListener | None = None) -> None:
        """``on_item(t_s, item)`` for everything read from now on; ``on_error(exc)`` when the device fails."""
        with self._lock:
            self._listeners = (*self._listeners, (on_item, on_error))

    def remove_listener(self, on_item: Listener[T]) -> None:
        with self._lock:
            self._listeners = tuple(entry for entry in self._listeners if entry[0] is not on_item)

    @property
    def started(self) -> bool:
        return self._thread.ident is not None

    @property
    def running(self) -> bool:
        """The reader thread is reading (started, not ended, not closed)."""
        return self._thread.is_alive()

    def start(self) -> None:
        self._started_t = self.clock()
        self._thread.start()

    def close(self) -> None:
        """Stop the reader, then close the device (once; later calls do nothing)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self.started and threading.current_thread() is not self._thread:
            self._thread.join(self.join_s)
        self._release()

    def stats(self) -> WireStats:
        now = self.clock()
        with self._lock:
            c = self._counters
            since = now - RATE_WINDOW_S
            recent = sum(1 for t in c.times if t > since)
            span = min(RATE_WINDOW_S, now - self._started_t) if self._started_t is not None else 0.0
            return WireStats(self.name, c.frames, c.bad_frames, recent / span if span > 0 else 0.0,
                             None if not c.times else max(0.0, now - c.times[-1]), c.last_error, c.errors,
                             c.reconnects, c.listener_errors, dict(c.counts))

    def __enter__(self) -> Wire[T]:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the reader's side (subclasses) ---------------------------------------------------------
    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep ``seconds`` unless the wire is closed first (True then)."""
        return self._stop.wait(seconds)

    def _run(self) -> None:
        """Read the device until :attr:`stopping`; hand each item to :meth:`_publish`."""
        raise NotImplementedError

    def _release(self) -> None:
        """Close the device (after the thread has stopped, or was never started)."""

    def _publish(self, t_s: float, item: T) -> None:
        with self._lock:
            self._counters.frames += 1
            self._counters.times.append(t_s)
            listeners = self._listeners
        for on_item, _ in listeners:
            try:
                on_item(t_s, item)
            except Exception:  # noqa: BLE001 - a listener's bug must not stop the wire (the kart's stops ride on it)
                with self._lock:
                    self._counters.listener_errors += 1

    def _bad(self, n: int = 1) -> None:
        if n:
            with self._lock:
                self._counters.bad_frames += n

    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counters.counts[key] = self._counters.counts.get(key, 0) + n

    def _failed(self, error: Exception | str) -> None:
        """The device failed (a read or write error, a lost connection): counted, and told to the error listeners."""
        with self._lock:
            self._counters.errors += 1
            self._counters.last_error = error_text(error)
            listeners = self._listeners
        exc = error if isinstance(error, Exception) else WireError(error)
        for _, on_error in listeners:
            if on_error is not None:
                try:
                    on_error(exc)
                except Exception:  # noqa: BLE001 - as for on_item
                    with self._lock:
                        self._counters.listener_errors += 1

    def _reconnected(self) -> None:
        with self._lock:
            self._counters.reconnects += 1

    def _guard(self) -> None:
        try:
            self._run()
        except Exception as exc:  # the device went away in a way the reader did not expect: counted, kept
            self.crash = exc
            self._failed(exc)
