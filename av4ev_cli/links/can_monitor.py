"""The CAN monitor's two loops: live (the CAN link's thread + a drawing tick) and replay.

Reception never waits for drawing: live frames are counted in the CAN link's thread
(:class:`~av4ev_cli.links.can_link.CanLink`, by a :class:`BusCounter` listening to it); the caller's
``on_tick`` (drawing, 4-10 Hz) only reads :meth:`BusStats.snapshot`. A replay counts frames in
batches and ticks by wall time. Both stop at ``duration_s`` of wall time, at the end of a replay,
or when the caller's ``stop()`` says so; KeyboardInterrupt and Terminated pass through after
the listener is taken off the link (the caller closes the link and the log writer).
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import Terminated, WorkFailed
from av4ev_cli.links.can_link import CanLink
from av4ev_cli.links.can_logs import ReplayStats
from av4ev_cli.links.can_stats import BusStats, Snapshot

TICK_S = 0.2  # drawing at 5 Hz
INTERRUPTED, TERMINATED = "interrupted (Ctrl-C)", "terminated (SIGTERM)"
BATCH = 2048  # replay frames counted per lock
GIVE_UP_ERRORS = 100  # consecutive reception errors (no good frame between): the interface is gone


@dataclass
class RunEnd:
    snapshot: Snapshot
    reason: str  # "duration", "replay ended", "stopped", "interrupted (Ctrl-C)", "terminated (SIGTERM)"
    replay: ReplayStats | None = None  # what a replay met: lines skipped, a log cut short

    @property
    def replay_stopped(self) -> str | None:
        """Why a replay ended early (a log cut short or damaged, and how far it was read), or None."""
        return None if self.replay is None else self.replay.stopped


class BusCounter:
    """A CAN link's listener: counts every frame into :class:`BusStats` (and the log writer, if any) and
    reception errors as dropped; never raises. ``failure`` says why counting is pointless: the interface
    failed :data:`GIVE_UP_ERRORS` times in a row, or the log could not be written."""

    def __init__(self, stats: BusStats, writer: Any = None, log_path: Path | None = None) -> None:
        self.stats, self.writer, self.log_path = stats, writer, log_path
        self.failure: str | None = None

    def attach(self, link: CanLink) -> None:
        link.add_listener(self, self.on_error)

    def detach(self, link: CanLink) -> None:
        link.remove_listener(self)

    def __call__(self, t_s: float, msg: Any) -> None:
        self.stats.on_message(msg)
        if self.writer is not None and self.failure is None:
            try:
                self.writer.on_message_received(msg)
            except Exception as exc:  # disk full, device gone: the main loop stops with exit 1
                self.failure = self.writer.failed(exc)

    def on_error(self, exc: Exception) -> None:
        self.stats.on_error(exc)
        if self.stats.consecutive_errors >= GIVE_UP_ERRORS and self.failure is None:
            self.failure = f"the CAN interface keeps failing ({self.stats.last_error}); stopped"


def run_live(link: CanLink, stats: BusStats, duration_s: float | None,
             on_tick: Callable[[Snapshot], None] | None = None, writer: Any = None, log_path: Path | None = None,
             stop: Callable[[], bool] | None = None, tick_s: float = TICK_S) -> RunEnd:
    """Monitor the bus of ``link`` (started here if it is not) until ``duration_s`` (wall clock) or ``stop()``;
    frames are timed by the bus (time.time())."""
    counter = BusCounter(stats, writer, log_path)
    counter.attach(link)
    if not link.started:
        link.start()
    t_end = None if duration_s is None else time.monotonic() + duration_s
    reason = "stopped"
    try:
        while True:
            now_m = time.monotonic()
            if t_end is not None and now_m >= t_end:
                reason = "duration"
                break
            if stop is not None and stop():
                break
            time.sleep(tick_s if t_end is None else max(0.0, min(tick_s, t_end - now_m)))
            if counter.failure is not None:
                raise WorkFailed(counter.failure)
            if writer is not None:
                writer.sync()
            if on_tick is not None:
                on_tick(stats.snapshot(time.time()))
    except KeyboardInterrupt:
        reason = INTERRUPTED
    except Terminated:
        reason = TERMINATED
    finally:
        counter.detach(link)
    if counter.failure is not None:
        raise WorkFailed(counter.failure)
    return RunEnd(stats.snapshot(time.time()), reason)


def run_replay(frames: Iterable[Any], stats: BusStats, duration_s: float | None = None,
               on_tick: Callable[[Snapshot], None] | None = None, writer: Any = None, log_path: Path | None = None,
               replay_stats: ReplayStats | None = None, tick_s: float = TICK_S, batch_size: int = BATCH) -> RunEnd:
    """Count every frame of a replay (``read_log``), ticking ``on_tick`` by wall time.

    ``batch_size=1`` for a paced (real-time) replay, so drawing keeps up with the frames.
    """
    it = iter(frames)
    t_end = None if duration_s is None else time.monotonic() + duration_s
    reason = "replay ended"
    try:
        _replay_loop(it, stats, t_end, on_tick, writer, log_path, tick_s, batch_size)
    except _Duration:
        reason = "duration"
    except KeyboardInterrupt:
        reason = INTERRUPTED
    except Terminated:
        reason = TERMINATED
    return RunEnd(stats.snapshot(), reason, replay_stats)


class _Duration(Exception):
    pass


def _replay_loop(it: Any, stats: BusStats, t_end: float | None, on_tick: Callable[[Snapshot], None] | None,
                 writer: Any, log_path: Path | None, tick_s: float, batch_size: int) -> None:
    next_tick = time.monotonic() + tick_s
    while True:
        batch = list(itertools.islice(it, batch_size))
        if not batch:
            break
        stats.count_many(batch)
        if writer is not None:
            try:
                for m in batch:
                    writer.on_message_received(m)
            except Exception as exc:  # disk full, device gone
                raise WorkFailed(writer.failed(exc)) from None
        now_m = time.monotonic()
        if on_tick is not None and now_m >= next_tick:
            next_tick = now_m + tick_s
            on_tick(stats.snapshot())
        if t_end is not None and now_m >= t_end:
            raise _Duration


def monitor_replay(path: Path, spec: Any, bitrate: int, duration_s: float | None,
                   on_tick: Callable[[Snapshot], None] | None, log_path: Path | None, realtime: bool = False,
                   where: str = "replay", log_where: str = "log") -> RunEnd:
    """A recorded log (``read_log``) counted into new :class:`BusStats`, and written to ``log_path`` if given.
    A file that is not a log fails before anything is written (InputError naming ``where``)."""
    from av4ev_cli.links.can_bus import open_writer
    from av4ev_cli.links.can_logs import read_log

    rstats = ReplayStats()
    frames = read_log(path, rstats, realtime=realtime, where=where)
    first = next(frames, None)  # a file that is not a log fails here, before any output is made
    writer = open_writer(log_path, spec, log_where) if log_path is not None else None
    every = frames if first is None else itertools.chain((first,), frames)
    with _log_closed(writer):
        return run_replay(every, BusStats(spec, bitrate), duration_s, on_tick, writer, log_path, rstats,
                          batch_size=1 if realtime else BATCH)


def monitor_live(link: CanLink, spec: Any, duration_s: float | None, on_tick: Callable[[Snapshot], None] | None,
                 log_path: Path | None, log_where: str = "log") -> RunEnd:
    """The bus of ``link`` counted into new :class:`BusStats` (timed from now), and logged to ``log_path``
    if given (see :func:`run_live`). The link is closed at the end, before the log."""
    from av4ev_cli.links.can_bus import open_writer

    writer = None
    try:
        writer = open_writer(log_path, spec, log_where) if log_path is not None else None
    except BaseException:
        link.close()
        raise
    with _log_closed(writer, before=link.close):
        stats = BusStats(spec, link.bitrate, start_time=time.time())
        return run_live(link, stats, duration_s, on_tick, writer, log_path)


@contextlib.contextmanager
def _log_closed(writer: Any, before: Callable[[], None] | None = None) -> Iterator[None]:
    """Run the block, then ``before()`` (the link closed: no frame reaches the writer after it) and put the log in
    place (an earlier file replaced only now: WorkFailed if the last writes fail); after a failure the log is
    closed quietly and an earlier file is left as it was."""
    try:
        yield
    except BaseException:
        if before is not None:
            before()
        if writer is not None:
            writer.abort()
        raise
    if before is not None:
        before()
    if writer is not None:
        writer.stop()
