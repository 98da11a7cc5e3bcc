"""The GNSS receiver, over the project's GNSS sources: NMEA on a serial port, or gpsd.

:class:`GnssLink` opens one source of :mod:`av4ev_cli.gnss.sources` and reads it in the link's thread:

* serial (``port``): NMEA fixes, and the same bytes through
  :class:`~av4ev_cli.gnss.heading.HeadingParser` (a tee of the port) for the dual-antenna heading
  (HDT, Septentrio ``$PSSN,HRP``). A fix is stamped with the arrival of its epoch's last byte (the
  parser hands an epoch on once the line has been quiet for ``read_timeout_s``), a heading when
  its bytes came. An unplugged receiver is opened again with backoff (``reconnects``).
* gpsd (``gpsd`` HOST:PORT): TPV fixes and ATT headings, stamped when the report arrives.

Listeners get ``(t_s, item)``: a :class:`~av4ev_cli.gnss.fix.Fix`, a
:class:`~av4ev_cli.gnss.heading.Heading`, or a :class:`~av4ev_cli.gnss.sources.base.SourceEvent`
(a disconnect also goes to ``last_error``). ``corrections`` (a :class:`~av4ev_cli.gnss.corrections.Corrections`)
gets every fix (its GGA) and the serial port as it opens (the RTCM goes to it). :meth:`GnssLink.items`
hands everything over as a source's iterator (record-waypoints). Opening errors are the sources'
InputErrors (``port``, ``baud``, ``server``).

Stats: ``frames`` fixes and headings handed on; ``counts``: ``fixes``, ``headings``.
"""

from __future__ import annotations

import contextlib
import queue
import time
from collections.abc import Callable, Iterator
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.heading import Heading, HeadingParser
from av4ev_cli.gnss.sources.base import TICK_S, Item, Source, SourceEvent
from av4ev_cli.links.wire import Wire

GnssItem = Fix | Heading | SourceEvent
DRIVE_READ_TIMEOUT_S = 0.01  # serial: an epoch is handed on 10 ms after its last byte


class GnssLink(Wire[GnssItem]):
    """One receiver, serial (``port``, ``baud``) or gpsd (``gpsd``); the first given is used."""

    name = "gnss"
    join_s = 2.0

    def __init__(self, port: str | None = None, baud: int = 115200, gpsd: str | None = None, *,
                 corrections: Any = None, clock: Callable[[], float] = time.monotonic,
                 read_timeout_s: float = DRIVE_READ_TIMEOUT_S) -> None:
        super().__init__(clock)
        self._tee: Any = None  # gnss.sources.serial.TeePort of the port open now
        self._headings = HeadingParser()
        self._corrections = corrections
        self.source: Source = self._open(port, baud, gpsd, read_timeout_s)

    def _open(self, port: str | None, baud: int, gpsd: str | None, read_timeout_s: float) -> Source:
        from av4ev_cli.gnss import sources

        if port is not None:
            from av4ev_cli.gnss.sources.serial import receiver_opener

            attach = None if self._corrections is None else self._corrections.attach_receiver_port
            make = receiver_opener(port, baud, read_timeout_s, attach=attach, on_bytes=self._on_bytes,
                                   clock=self.clock)

            def opener() -> Any:
                self._tee = make()
                return self._tee

            return sources.serial_port(port, baud, opener=opener)
        if gpsd is not None:
            return sources.gpsd(gpsd)
        raise InputError("give a serial port or a gpsd address", "gnss_port")

    @property
    def label(self) -> str:
        return self.source.label

    def discard_input(self) -> None:
        """Throw away the NMEA queued on a serial port while no one read it (old)."""
        if self._tee is not None:
            with contextlib.suppress(Exception):
                self._tee.port.reset_input_buffer()

    def items(self, tick_s: float = TICK_S) -> Iterator[Item]:
        """Everything read from now on as a source's items: fixes, headings, events, and a ``None`` tick at
        least every ``tick_s`` (s), also while items flow. Starts the link; the link is closed when the
        iterator is. A reader thread that failed raises its error here."""
        got: queue.SimpleQueue[GnssItem] = queue.SimpleQueue()
        self.add_listener(lambda _t, item: got.put(item))
        if not self.started:
            self.start()
        next_tick = time.monotonic() + tick_s
        try:
            while True:
                try:
                    yield got.get(timeout=max(0.0, next_tick - time.monotonic()))
                except queue.Empty:
                    if not self.running:
                        yield from _drain(got)  # what came just before the reader ended
                        if self.crash is not None:
                            raise self.crash from None
                        return
                if time.monotonic() >= next_tick:
                    next_tick = time.monotonic() + tick_s
                    yield None
        finally:
            self.close()

    def as_source(self, tick_s: float = TICK_S) -> Source:
        """This link as a GNSS source (its label, NMEA parser, counts and :meth:`items`) for code that iterates
        one (record-waypoints); closing it closes the link."""
        return _LinkSource(self, tick_s)

    # --- the reader thread ---------------------------------------------------------------------
    def _on_bytes(self, data: bytes) -> None:
        t = self.clock()
        for head in self._headings.feed(data):
            self._count("headings")
            self._publish(t, head)

    def _run(self) -> None:
        try:
            for item in self.source:  # live sources yield an idle tick at least every 0.1 s
                if self.stopping:
                    return
                if item is not None:
                    self._take(item)
        finally:
            self.source.close()  # in this thread: a running generator cannot be closed from another

    def _take(self, item: GnssItem) -> None:
        if isinstance(item, Fix):
            if self._corrections is not None:
                self._corrections.on_fix(item)
            # serial: the epoch's last byte (the parser emits it once the line is quiet)
            tee_t = self._tee.last_data_t if self._tee is not None else None
            self._count("fixes")
            self._publish(tee_t if tee_t is not None else self.clock(), item)
            return
        if isinstance(item, Heading):  # gpsd's ATT (serial headings come through the tee)
            self._count("headings")
        elif item.kind == "disconnected":
            self._failed(item.message)
        elif item.kind == "reconnected":
            self._reconnected()
        self._publish(self.clock(), item)

    def _release(self) -> None:
        if not self.started:  # never started: the source is closed here
            self.source.close()


def _drain(got: queue.SimpleQueue[GnssItem]) -> Iterator[GnssItem]:
    while True:
        try:
            yield got.get_nowait()
        except queue.Empty:
            return


class _LinkSource(Source):
    """A :class:`GnssLink` handed over as a :class:`Source`."""

    def __init__(self, link: GnssLink, tick_s: float) -> None:
        super().__init__(link.label, link.items(tick_s), link.source.parser, link.source.counts)
        self._link = link

    def close(self) -> None:
        super().close()
        self._link.close()  # also when the items were never asked for
