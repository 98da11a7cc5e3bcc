"""The CAN monitor's two loops: live (python-can Notifier thread + a drawing tick) and replay.

Reception never waits for drawing: live frames are counted in the Notifier's thread; the caller's
``on_tick`` (drawing, 4-10 Hz) only reads :meth:`BusStats.snapshot`. A replay counts frames in
batches and ticks by wall time. Both stop at ``duration_s`` of wall time, at the end of a replay,
or when the caller's ``stop()`` says so; KeyboardInterrupt and Terminated pass through after
the bus, notifier and log writer are closed.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import Terminated, WorkFailed
from av4ev_cli.links.can_stats import BusStats, Snapshot

TICK_S = 0.2  # drawing at 5 Hz
INTERRUPTED, TERMINATED = "interrupted (Ctrl-C)", "terminated (SIGTERM)"
BATCH = 2048  # replay frames counted per lock
GIVE_UP_ERRORS = 100  # consecutive reception errors (no good frame between): the interface is gone
ERROR_PAUSE_S = 0.02  # after a few errors in a row, do not spin on a dead device


@dataclass
class RunEnd:
    snapshot: Snapshot
    reason: str  # "duration", "replay ended", "stopped", "interrupted (Ctrl-C)", "terminated (SIGTERM)"
    replay_stopped: str | None = None  # why a replay ended early (a torn log)


class _Listener:
    """python-can listener: counts frames into BusStats and the log writer; never raises."""

    def __init__(self, stats: BusStats, writer: Any = None) -> None:
        self.stats = stats
        self.writer = writer
        self.write_error: BaseException | None = None

    def on_message_received(self, msg: Any) -> None:
        self.stats.on_message(msg)
        if self.writer is not None and self.write_error is None:
            try:
                self.writer.on_message_received(msg)
            except Exception as exc:  # disk full, device gone: the main loop stops with exit 1
                self.write_error = exc

    def __call__(self, msg: Any) -> None:
        self.on_message_received(msg)

    def on_error(self, exc: Exception) -> bool:
        handled = self.stats.on_error(exc)
        if self.stats.consecutive_errors > 10:
            time.sleep(ERROR_PAUSE_S)
        return handled

    def stop(self) -> None:
        pass


def _check_writer(listener: _Listener, log_path: Path | None) -> None:
    if listener.write_error is not None:
        raise WorkFailed(f"could not write {log_path}: {listener.write_error}; stopped")


def run_live(bus: Any, stats: BusStats, duration_s: float | None, on_tick: Callable[[Snapshot], None] | None = None,
             writer: Any = None, log_path: Path | None = None, stop: Callable[[], bool] | None = None,
             tick_s: float = TICK_S) -> RunEnd:
    """Monitor ``bus`` until ``duration_s`` (wall clock) or ``stop()``; frames are timed by time.time()."""
    import can

    listener = _Listener(stats, writer)
    notifier = can.Notifier(bus, [listener], timeout=0.05)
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
            _check_writer(listener, log_path)
            if stats.consecutive_errors >= GIVE_UP_ERRORS:
                raise WorkFailed(f"the CAN interface keeps failing ({stats.last_error}); stopped")
            if writer is not None:
                writer.sync()
            if on_tick is not None:
                on_tick(stats.snapshot(time.time()))
    except KeyboardInterrupt:
        reason = INTERRUPTED
    except Terminated:
        reason = TERMINATED
    finally:
        notifier.stop(timeout=1.0)
    _check_writer(listener, log_path)
    return RunEnd(stats.snapshot(time.time()), reason)


def run_replay(frames: Iterable[Any], stats: BusStats, duration_s: float | None = None,
               on_tick: Callable[[Snapshot], None] | None = None, writer: Any = None, log_path: Path | None = None,
               replay_stats: Any = None, tick_s: float = TICK_S, batch_size: int = BATCH) -> RunEnd:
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
    return RunEnd(stats.snapshot(), reason, getattr(replay_stats, "stopped", None))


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
            except Exception as exc:
                raise WorkFailed(f"could not write {log_path}: {exc}; stopped") from None
        now_m = time.monotonic()
        if on_tick is not None and now_m >= next_tick:
            next_tick = now_m + tick_s
            on_tick(stats.snapshot())
        if t_end is not None and now_m >= t_end:
            raise _Duration
