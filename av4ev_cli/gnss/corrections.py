"""RTK corrections for a live receiver: one NTRIP client, where its RTCM goes, and the fix it reports.

Used the same way by ``record-waypoints``, ``preflight`` and ``drive --backend kart``:

* the corrections go to the receiver's own NMEA port (most receivers take RTCM on their input):
  whoever reads NMEA from that port attaches it to :attr:`Corrections.port` when it opens it;
* or to a port of their own (``rtcm_port``, a second UART of the receiver; required with gpsd,
  which owns the NMEA port), opened here;
* every fix the reader sees goes to :meth:`Corrections.on_fix`, so the caster of a VRS
  mountpoint gets the receiver's own position as GGA, and the report shows the receiver's
  differential age (GGA field 13) next to the age of the last correction forwarded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.ntrip import GGA_INTERVAL_S, NtripClient, NtripUrl, SharedPort


@dataclass(frozen=True)
class CorrectionsConfig:
    """What ``--ntrip`` asked for. ``password`` is never printed, logged or written (see ntrip.redact)."""

    url: NtripUrl
    password: str = field(repr=False)
    rtcm_port: str | None = None  # None: the receiver's NMEA port
    rtcm_baud: int = 115200
    gga_interval_s: float = GGA_INTERVAL_S


class Corrections:
    """An NTRIP client feeding one receiver; ``start()`` connects (errors raise there), ``stop()``."""

    def __init__(self, cfg: CorrectionsConfig) -> None:
        self.cfg = cfg
        self.port = SharedPort()
        self._extra: Any = None
        self.latest: Fix | None = None
        self.client = NtripClient(cfg.url, cfg.password, self.port, position=lambda: self.latest,
                                  gga_interval_s=cfg.gga_interval_s)

    @property
    def label(self) -> str:
        return self.client.label

    def on_fix(self, fix: Fix) -> None:
        """The receiver's latest fix (for the caster's GGA and the receiver's differential age)."""
        self.latest = fix

    def start(self) -> None:
        """Open ``rtcm_port`` if given, then connect to the caster (InputError / WorkFailed as NtripClient)."""
        if self.cfg.rtcm_port is not None:
            from av4ev_cli.serial_port import open_serial

            self._extra = self.port.attach(open_serial(self.cfg.rtcm_port, self.cfg.rtcm_baud, "rtcm_port",
                                                       timeout_s=0, write_timeout_s=1.0))
        try:
            self.client.start()
        except BaseException:
            self._close_extra()
            raise

    def attach_receiver_port(self, port: Any) -> Any:
        """The reader of the receiver's NMEA port opened ``port``: corrections go there (unless
        ``rtcm_port`` was given). Returns ``port``."""
        if self.cfg.rtcm_port is None:
            self.port.attach(port)
        return port

    def wait_first_frame(self, timeout_s: float) -> bool:
        """Block until a good frame was forwarded, or ``timeout_s``; True if one was."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.client.snapshot()["frames"] > 0:
                return True
            time.sleep(0.05)
        return self.client.snapshot()["frames"] > 0

    def report(self) -> dict[str, Any]:
        """The ``ntrip`` object of ``--json``: the client's counters and the receiver's differential age."""
        snap = self.client.snapshot()
        snap["receiver_diff_age_s"] = None if self.latest is None else self.latest.diff_age_s
        return snap

    def rows(self) -> list[tuple[str, str]]:
        """The live view's lines (name, value)."""
        s = self.report()
        types = " ".join(f"{k}×{v}" for k, v in s["by_type"].items()) or "-"
        age = "-" if s["correction_age_s"] is None else f"{s['correction_age_s']:.1f} s"
        rx = "-" if s["receiver_diff_age_s"] is None else f"{s['receiver_diff_age_s']:.1f} s"
        return [("corrections", f"{s['bytes_per_s']:.0f} B/s, {s['frames']} frames, {s['bad_crc_frames']} bad CRC"),
                ("RTCM types", types), ("correction age", age), ("receiver diff age", rx),
                ("GGA sent", str(s["gga_sent"]))]

    def events(self) -> list[Any]:
        return self.client.events()

    def _close_extra(self) -> None:
        if self._extra is not None:
            import contextlib

            with contextlib.suppress(Exception):
                self._extra.close()
            self._extra = None

    def stop(self) -> None:
        try:
            self.client.stop()
        finally:
            self._close_extra()

    def __enter__(self) -> Corrections:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
