"""The laptop end of the MCS serial link: reports in (decoded in the link's thread), commands out.

:class:`McsLink` opens the port (115200 8N1, InputError naming ``where``), and its thread decodes
the 35-byte reports (:mod:`av4ev_cli.links.mcs_protocol`) and hands each on, ``info`` (measured)
and ``cmmd`` (the command echoed) alike, stamped (the link's clock) when its bytes came. Commands
go out from the caller's thread: :meth:`McsLink.send` raises the port's error, :meth:`McsLink.write`
never does. Either way a failure counts; :data:`LOST_AFTER` reads or writes failing in a row mean
the port is gone (``lost`` says why): the cable came out, or the emulator ended.

Stats: ``frames`` good reports, ``bad_frames`` corrupt ones; ``counts``: ``bytes_in``, ``info``,
``cmmd``, ``sent``, ``write_errors``.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable

from av4ev_cli.links import mcs_protocol
from av4ev_cli.links.mcs_protocol import Report
from av4ev_cli.links.wire import Wire, error_text

LOST_AFTER = 5  # reads or writes failing in a row: the MCS's port is gone (unplugged, the emulator ended)
READ_BYTES = 256
LOST_PAUSE_S = 0.05  # after a failed read, before the next


class McsLink(Wire[Report]):
    """Reports from the MCS to the listeners; ``send``/``write`` a command (steer deg, speed m/s)."""

    name = "mcs"

    def __init__(self, device: str, baud: int = mcs_protocol.BAUD, where: str = "mcs_port",
                 clock: Callable[[], float] = time.monotonic) -> None:
        from av4ev_cli.serial_port import open_serial

        super().__init__(clock)
        self.port = open_serial(device, baud, where)
        self.decoder = mcs_protocol.ReportDecoder()
        self._failures_in_row = 0
        self.lost: str | None = None  # why the port is gone (LOST_AFTER failures in a row), else None

    @property
    def sent(self) -> int:
        """Commands written."""
        return self.stats().counts.get("sent", 0)

    def discard_input(self) -> None:
        """Throw away the reports queued while the port stood open unread (they are old)."""
        with contextlib.suppress(Exception):
            self.port.reset_input_buffer()

    def send(self, steer_deg: float, speed_mps: float) -> None:
        """Write one command (the steer clamped to the plausible range); the port's error is counted and raised."""
        steer = max(-mcs_protocol.MAX_ABS_STEER_DEG, min(mcs_protocol.MAX_ABS_STEER_DEG, steer_deg))
        try:
            self.port.write(mcs_protocol.encode_command(steer, speed_mps))
        except Exception as exc:
            self._count("write_errors")
            self._port_failed(exc)
            raise
        self._count("sent")

    def write(self, steer_deg: float, speed_mps: float) -> None:
        """:meth:`send`, never raising (the drive: a failure shows as ``lost`` and in the stats)."""
        with contextlib.suppress(Exception):
            self.send(steer_deg, speed_mps)

    def _port_failed(self, exc: Exception) -> None:
        self._failed(exc)
        self._failures_in_row += 1
        if self._failures_in_row >= LOST_AFTER and self.lost is None:
            self.lost = error_text(exc)

    def _run(self) -> None:
        while not self.stopping:
            try:
                data = self.port.read(READ_BYTES)
            except Exception as exc:  # the port went away: the feedback goes stale, then the link is lost
                self._port_failed(exc)
                self.wait(LOST_PAUSE_S)
                continue
            if not data:
                continue
            self._failures_in_row = 0
            self._count("bytes_in", len(data))
            corrupt = self.decoder.stats.corrupt
            reports = self.decoder.feed(data)
            self._bad(self.decoder.stats.corrupt - corrupt)
            t = self.clock()
            for rep in reports:
                self._count(rep.kind)
                self._publish(t, rep)

    def _release(self) -> None:
        with contextlib.suppress(Exception):
            self.port.flush()
        self.port.close()
