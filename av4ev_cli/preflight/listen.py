"""Listeners: each opens one device, gathers what it hears for the duration in a thread, and closes.

They never move the kart: the CAN listener only receives; the MCS listener sends only neutral
(steer 0, speed 0) at 10 Hz, which the MCS echoes in its ``cmmd`` reports when it is in
autonomous mode; the IMU listener reads registers and sets the BNO055's IMU mode (as the drive does).
Times are ``time.monotonic()`` seconds since :meth:`start`. Opening errors are InputErrors naming the
parameter (``mcs_port``, ``gnss_port``, ``gpsd``, ``imu_port``, ``interface``).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.errors import InputError, WorkFailed

NEUTRAL_PERIOD_S = 0.1
NEUTRAL_SETTLE_S = 0.3  # cmmd echoes after this long from the first neutral command count


class _Thread:
    """start() / join(): ``_run(stop)`` in a daemon thread; an exception ends it and is kept in ``error``."""

    name = "listener"

    def __init__(self) -> None:
        self.stop = threading.Event()
        self.error: str | None = None
        self.t0 = 0.0
        self._thread = threading.Thread(target=self._guard, name=self.name, daemon=True)

    def start(self) -> None:
        self.t0 = time.monotonic()
        self._thread.start()

    @property
    def started(self) -> bool:
        return self._thread.ident is not None

    def now(self) -> float:
        return time.monotonic() - self.t0

    def _guard(self) -> None:
        try:
            self._run()
        except Exception as exc:  # the device went away: reported as a failing check, never raised
            self.error = f"{type(exc).__name__}: {exc}"

    def _run(self) -> None:
        raise NotImplementedError

    def finish(self) -> None:
        self.stop.set()
        self._thread.join(3.0)
        self.close()

    def close(self) -> None:
        pass


def _serial(device: str, baud: int, where: str, timeout: float = 0.05) -> Any:
    from av4ev_cli.serial_port import open_serial

    return open_serial(device, baud, where, timeout_s=timeout)


class McsListener(_Thread):
    """The MCS link: decodes reports, sends neutral commands."""

    name = "preflight-mcs"

    def __init__(self, device: str, baud: int = 115200) -> None:
        from av4ev_cli.links import mcs_serial

        super().__init__()
        self.port = _serial(device, baud, "mcs_port")
        self.decoder = mcs_serial.ReportDecoder()
        self.bytes_in = 0
        self.info_speeds: list[float] = []
        self.echoes: list[tuple[float, float]] = []
        self.first_sent: float | None = None
        self.sent = 0
        self._neutral = mcs_serial.encode_command(0.0, 0.0)

    def start(self) -> None:
        with contextlib.suppress(Exception):  # reports queued while the port stood open unread are old
            self.port.reset_input_buffer()
        super().start()

    def _run(self) -> None:
        next_send = 0.0
        while not self.stop.is_set():
            t = self.now()
            if t >= next_send:
                self.port.write(self._neutral)
                self.sent += 1
                if self.first_sent is None:
                    self.first_sent = t
                next_send = t + NEUTRAL_PERIOD_S
            data = self.port.read(256)
            if not data:
                continue
            self.bytes_in += len(data)
            t = self.now()
            for rep in self.decoder.feed(data):
                if rep.kind == "info":
                    self.info_speeds.append(rep.speed_mps)
                elif self.first_sent is not None and t - self.first_sent >= NEUTRAL_SETTLE_S:
                    self.echoes.append((rep.steer_rad, rep.speed_mps))

    def close(self) -> None:
        if self.sent:  # the last word is neutral; a listener that never started sends nothing
            with contextlib.suppress(Exception):
                self.port.write(self._neutral)
                self.port.flush()
        self.port.close()


class CanListener(_Thread):
    """The CAN bus, receive only, through the monitor's own counting (links/can_stats)."""

    name = "preflight-can"

    def __init__(self, interface: str, channel: str | None, bitrate: int, sample_point: float | None,
                 duration_s: float, dbc: Any) -> None:
        from av4ev_cli.links.can_bus import open_bus
        from av4ev_cli.links.can_stats import BusStats

        super().__init__()
        self.interface, self.dbc, self.duration_s = interface, dbc, duration_s
        self.bus = open_bus(interface, channel, bitrate, sample_point)
        self.stats = BusStats(dbc, bitrate, start_time=time.time())
        self.snapshot: Any = None

    def _run(self) -> None:
        from av4ev_cli.links.can_monitor import run_live

        try:
            end = run_live(self.bus, self.stats, self.duration_s, stop=self.stop.is_set)
            self.snapshot = end.snapshot
        except WorkFailed as exc:
            self.error = str(exc)

    def close(self) -> None:
        from av4ev_cli.links.can_bus import close_bus

        if self.snapshot is None:
            self.snapshot = self.stats.snapshot(time.time())
        close_bus(self.bus)


@dataclass
class GnssObs:
    """What the receiver said: per fix (arrival s, Fix), differential ages, dual-antenna headings, clock offsets."""

    fixes: list[tuple[float, Any]] = field(default_factory=list)
    diff_ages_s: list[float] = field(default_factory=list)
    headings: int = 0
    clock_offsets_s: list[float] = field(default_factory=list)


def _utc_seconds(utc: str | None) -> float | None:
    """UNIX seconds of a fix's ISO time with a date; None without a date."""
    import datetime as dt

    if not utc or "T" not in utc:
        return None
    try:
        return dt.datetime.fromisoformat(utc.replace("Z", "+00:00")).timestamp()
    except ValueError:
        return None


class GnssListener(_Thread):
    """The receiver through the project's GNSS sources: NMEA on a serial port (fixes, GGA differential
    age, HDT/HRP headings through a tee of the same bytes) or gpsd's fixes.

    ``on_fix`` gets every fix (the NTRIP client's GGA); ``attach`` gets the serial port when it opens
    (the RTCM corrections go to it).
    """

    name = "preflight-gnss"

    def __init__(self, port: str | None = None, baud: int = 115200, gpsd: str | None = None,
                 on_fix: Callable[[Any], None] | None = None, attach: Callable[[Any], Any] | None = None) -> None:
        super().__init__()
        self.obs = GnssObs()
        self._on_fix_cb = on_fix
        if port is not None:
            from av4ev_cli.gnss.heading import HeadingParser
            from av4ev_cli.gnss.sources.serial import receiver_opener, serial_port

            heads = HeadingParser()

            def count_headings(data: bytes) -> None:
                self.obs.headings += sum(1 for _ in heads.feed(data))

            opener = receiver_opener(port, baud, 0.01, attach=attach, on_bytes=count_headings)
            with _rename("port", "gnss_port"), _rename("baud", "gnss_baud"):
                self.source = serial_port(port, baud, opener=opener)
        elif gpsd is not None:
            from av4ev_cli.gnss.sources.gpsd import gpsd as open_gpsd

            with _rename("server", "gpsd"):
                self.source = open_gpsd(gpsd)
        else:
            raise InputError("give a serial port or a gpsd address", "gnss_port")

    def restart(self) -> None:
        """Forget what was heard so far and count from now (the corrections have just begun to flow)."""
        self.obs = GnssObs()
        self.t0 = time.monotonic()

    def _on_fix(self, fix: Any) -> None:
        if self._on_fix_cb is not None:
            self._on_fix_cb(fix)
        if fix.lat_deg is None:
            return
        t = self.now()
        self.obs.fixes.append((t, fix))
        if fix.diff_age_s is not None:
            self.obs.diff_ages_s.append(fix.diff_age_s)
        utc = _utc_seconds(fix.utc)
        if utc is not None:
            self.obs.clock_offsets_s.append(time.time() - utc)

    def _run(self) -> None:
        from av4ev_cli.gnss.fix import Fix
        from av4ev_cli.gnss.heading import Heading
        from av4ev_cli.gnss.sources.base import SourceEvent

        try:
            for item in self.source:  # live sources yield an idle tick at least every 0.1 s
                if self.stop.is_set():
                    return
                if isinstance(item, Fix):
                    self._on_fix(item)
                elif isinstance(item, Heading):  # gpsd's ATT (serial headings are counted by the tee)
                    self.obs.headings += 1
                elif isinstance(item, SourceEvent) and item.kind == "disconnected" and self.error is None:
                    self.error = item.message  # the port went away (it may come back): a FAIL all the same
        finally:
            self.source.close()  # in this thread: a running generator cannot be closed from another

    def close(self) -> None:
        if self._thread.ident is None:  # never started
            self.source.close()


@contextlib.contextmanager
def _rename(old: str, new: str) -> Any:
    try:
        yield
    except InputError as exc:
        if exc.where == old:
            raise InputError(exc.detail, new) from None
        raise


class ImuListener(_Thread):
    """The BNO055: chip id, IMU mode, motion polled at 20 Hz, calibration status at the end."""

    name = "preflight-imu"
    PERIOD_S = 0.05

    def __init__(self, device: str, baud: int = 115200) -> None:
        from av4ev_cli.links import bno055

        super().__init__()
        self.port = _serial(device, baud, "imu_port", timeout=0.01)
        self.dev = bno055.Bno055(self.port)
        cid = self.dev.chip_id()
        if cid != bno055.CHIP_ID_VALUE:
            self.port.close()
            raise InputError("no answer from the BNO055 (chip id register)" if cid is None else
                             f"chip id 0x{cid:02X}, a BNO055 reads 0xA0", "imu_port")
        self.mode_ok = self.dev.set_mode(bno055.MODE_IMU)
        self.rates: list[float] = []
        self.calibration: tuple[int, int, int, int] | None = None

    def _run(self) -> None:
        while not self.stop.is_set():
            m = self.dev.motion()
            if m is not None:
                self.rates.append(m.yaw_rate_radps)
            self.stop.wait(self.PERIOD_S)
        self.calibration = self.dev.calibration()

    def close(self) -> None:
        self.port.close()
