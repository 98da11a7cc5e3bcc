"""NMEA 0183 from a serial port (pyserial), read in chunks; reconnects with backoff if the device goes away."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.sources.base import CHUNK_BYTES, TICK_S, Item, Source, SourceEvent, close_quietly, reconnect

if TYPE_CHECKING:
    from av4ev_cli.gnss.nmea import NmeaStreamParser


class TeePort:
    """A pyserial port whose reads also go to ``on_bytes`` (the heading parser, say): one reader,
    two parsers of the same bytes. ``last_data_t`` is ``clock()`` when bytes last came; writes
    (RTCM corrections to the receiver) go straight to the port."""

    def __init__(self, port: Any, on_bytes: Callable[[bytes], None], clock: Callable[[], float]) -> None:
        self.port, self.on_bytes, self.clock = port, on_bytes, clock
        self.last_data_t: float | None = None

    def read(self, n: int) -> bytes:
        data = self.port.read(n)
        if data:
            self.last_data_t = self.clock()
            self.on_bytes(data)
        return bytes(data)

    @property
    def in_waiting(self) -> int:
        return int(self.port.in_waiting)

    def write(self, data: bytes) -> int:
        return int(self.port.write(data) or 0)

    def flush(self) -> None:
        self.port.flush()

    def close(self) -> None:
        self.port.close()


def receiver_opener(device: str, baud: int, timeout_s: float = TICK_S, *,
                    attach: Callable[[Any], Any] | None = None, on_bytes: Callable[[bytes], None] | None = None,
                    clock: Callable[[], float] = time.monotonic) -> Callable[[], Any]:
    """What :func:`serial_port` opens the receiver's port with (again after an unplug).

    ``attach`` gets each pyserial port as it opens (the RTCM corrections are written to it);
    ``on_bytes`` makes the port a :class:`TeePort`, so the same bytes also reach another parser.
    A write waits at most 1 s (a receiver that stops reading cannot block the writer).
    """
    def opener() -> Any:
        import serial

        raw = serial.Serial(device, baud, timeout=timeout_s, write_timeout=1.0)
        if attach is not None:
            attach(raw)
        return raw if on_bytes is None else TeePort(raw, on_bytes, clock)

    return opener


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
    open_port = opener or receiver_opener(device, baud)
    errors = (serial.SerialException, OSError, ValueError)
    try:
        port = open_port()
    except errors as exc:
        from av4ev_cli.serial_port import os_reason

        raise InputError(f"cannot open the serial port {device}: {os_reason(exc)}", "port") from None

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

    # the port is open from here: closing a source never read (its generator never started) closes it too
    return Source(f"serial {device} @ {baud} baud", gen(), nmea, on_close=lambda: close_quietly(port))
