"""NMEA 0183 from a serial port (pyserial), read in chunks; reconnects with backoff if the device goes away."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.sources.base import CHUNK_BYTES, TICK_S, Item, Source, SourceEvent, close_quietly, reconnect

if TYPE_CHECKING:
    from av4ev_cli.gnss.nmea import NmeaStreamParser


def serial_port(device: str, baud: int, parser: NmeaStreamParser | None = None,
                opener: Callable[..., Any] | None = None) -> Source:
    """The fixes a receiver on ``device`` sends at ``baud``.

    The first open failing is an InputError (``port``, or ``baud`` when it is not > 0: a wrong
    device name); later failures (unplugged cable) are retried and reported as events.
    """
    import serial

    if baud <= 0:
        raise InputError(f"must be > 0, got {baud}", "baud")
    from av4ev_cli.gnss.nmea import NmeaStreamParser  # pynmea2 when a source opens

    nmea = parser if parser is not None else NmeaStreamParser()
    open_port = opener or (lambda: serial.Serial(device, baud, timeout=TICK_S))
    errors = (serial.SerialException, OSError, ValueError)
    try:
        port = open_port()
    except errors as exc:
        raise InputError(f"cannot open serial port {device}: {exc}", "port") from None

    def gen() -> Iterator[Item]:
        nonlocal port
        failures = 0
        try:
            while True:
                try:
                    data = port.read(max(1, port.in_waiting))
                    if data:
                        failures = 0
                        more = port.in_waiting
                        if more:
                            data += port.read(min(more, CHUNK_BYTES))
                        yield from nmea.feed(data)
                    else:  # the line went quiet: the epoch is complete
                        yield from nmea.flush()
                        yield None
                    continue
                except errors as exc:
                    err = exc
                yield from nmea.flush()
                close_quietly(port)
                yield SourceEvent("disconnected", f"serial port {device} lost ({err}); reconnecting")
                port = yield from reconnect(open_port, errors, failures, f"serial port {device}")
                failures += 1
        finally:
            close_quietly(port)

    return Source(f"serial {device} @ {baud} baud", gen(), nmea)
