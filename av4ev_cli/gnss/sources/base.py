"""The one interface every GNSS source implements, and the helpers they share.

A :class:`Source` is an iterable of :data:`Item` with a ``label`` for the user, the NMEA
``parser`` when it reads NMEA (its counters go into the summary) and ``close()``. An item
is a :class:`Fix`, a :class:`SourceEvent` (something to tell the user, e.g. a reconnect),
or ``None``, an idle tick that live sources yield at least every :data:`TICK_S` seconds so
the caller can flush its journal, redraw and notice a quiet receiver. Opening errors are
InputErrors naming the source's parameter (``port``, ``server``, ``bag``, ``topic``).
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.heading import Heading

if TYPE_CHECKING:
    from av4ev_cli.gnss.nmea import NmeaStreamParser

TICK_S = 0.1  # live sources yield an idle tick at least this often
CHUNK_BYTES = 65536
BACKOFF_S = (0.5, 1.0, 2.0, 4.0, 5.0)  # reconnect delays; the last repeats


@dataclass(frozen=True)
class SourceEvent:
    """Something the user should hear about: ``kind`` is disconnected, reconnected, note."""

    kind: str
    message: str


Item = Fix | Heading | SourceEvent | None  # Heading: a dual-antenna heading (gpsd ATT)


class Source:
    """A stream of items from one receiver, file or simulator. Iterate it once; ``close()`` stops it.

    ``counts``: what a source counts beyond the parser's stream stats (gpsd's skipped reports), or None;
    ``on_close``: what else ``close()`` releases (the port a source opened before it was first read)."""

    counts: Any = None

    def __init__(self, label: str, items: Iterator[Item], parser: NmeaStreamParser | None = None,
                 counts: Any = None, on_close: Callable[[], None] | None = None) -> None:
        self.label = label  # e.g. "serial /dev/ttyACM0 @ 115200 baud", for the user and the track's source
        self.parser = parser
        self._items = items
        self._on_close = on_close
        if counts is not None:
            self.counts = counts

    def __iter__(self) -> Iterator[Item]:
        return self._items

    def __next__(self) -> Item:
        return next(self._items)

    def close(self) -> None:
        close = getattr(self._items, "close", None)
        if close is not None:
            close()
        if self._on_close is not None:
            self._on_close()


def sleep_ticks(seconds: float) -> Iterator[None]:
    """Sleep in TICK_S steps, yielding ticks (keeps Ctrl-C, SIGTERM and the journal responsive)."""
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(TICK_S, left))
        yield None


def paced(items: Iterator[Item], realtime: bool) -> Iterator[Item]:
    """Pass items through; with ``realtime`` wait so fixes come at their receiver-time spacing."""
    if not realtime:
        yield from items
        return
    t0_wall = t0_fix = 0.0
    started = False
    for item in items:
        if isinstance(item, Fix) and item.time_s is not None:
            if not started:
                t0_wall, t0_fix, started = time.monotonic(), item.time_s, True
            else:
                yield from sleep_ticks(max(0.0, (item.time_s - t0_fix) - (time.monotonic() - t0_wall)))
        yield item


def close_quietly(link: Any) -> None:
    with contextlib.suppress(Exception):
        link.close()


def reconnect(open_link: Callable[[], Any], errors: tuple[type[BaseException], ...], failures: int,
              name: str) -> Generator[Item, None, Any]:
    """Re-open a lost link with backoff, yielding ticks; returns the new handle.

    ``failures`` counts losses since data last arrived, so a link that connects and
    drops again at once (a flapping device or a gpsd that closes at once) waits longer
    each time instead of retrying every half second.
    """
    attempts = 0
    while True:
        yield from sleep_ticks(BACKOFF_S[min(failures + attempts, len(BACKOFF_S) - 1)])
        attempts += 1
        try:
            link = open_link()
        except errors:
            yield None
            continue
        yield SourceEvent("reconnected", f"{name} back after {attempts} attempt(s)")
        return link


def finite_or_none(v: Any) -> float | None:
    """A finite number as float; None for anything else (bool, text, NaN, missing)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    f = float(v)
    return f if math.isfinite(f) else None
