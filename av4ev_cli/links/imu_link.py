"""The BNO055 on its UART: the chip checked once, then heading and yaw rate polled in the link's thread.

:class:`ImuLink` opens the port (InputError naming ``imu_port``), reads the chip id once (no answer
or another chip: an InputError, the port closed again) and sets the operating mode (IMU: no
magnetometer, the heading's zero is where the chip woke up). Its thread then polls the motion
registers at ``rate_hz`` on a fixed schedule and hands each answer on as a
:class:`~av4ev_cli.links.bno055_protocol.Motion`, stamped (the link's clock) when it came.
Timeouts and error statuses are counted (``bad_frames``, ``counts``), never raised: the samples
stop and the drive's heading goes stale. :meth:`ImuLink.read_calibration` may be called while it polls.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.links.bno055_protocol import (
    BAUD,
    CALIB_STAT,
    CHIP_ID,
    CHIP_ID_VALUE,
    GYR_DATA,
    MODE_IMU,
    OPR_MODE,
    WRITE_SUCCESS,
    Motion,
    Response,
    ResponseDecoder,
    decode_motion,
    read_request,
    write_request,
)
from av4ev_cli.links.wire import Wire

LOST_PAUSE_S = 0.05  # after the port fails, before the next poll


class Bno055:
    """Request/response over a pyserial-like port (``write``, ``read``, ``in_waiting``)."""

    def __init__(self, port: Any, timeout_s: float = 0.05) -> None:
        self.port = port
        self.timeout_s = timeout_s
        self.decoder = ResponseDecoder()
        self.timeouts = 0
        self.errors = 0

    def _transact(self, request: bytes) -> Response | None:
        self.decoder.clear()  # a late answer to an earlier request must not pass for this one
        self.port.write(request)
        end = time.monotonic() + self.timeout_s
        while time.monotonic() < end:
            data = self.port.read(max(1, getattr(self.port, "in_waiting", 0) or 1))
            if data:
                got = self.decoder.feed(data)
                if got:
                    if not got[0].ok:
                        self.errors += 1
                    return got[0]
        self.timeouts += 1
        return None

    def read(self, reg: int, length: int, retries: int = 2) -> bytes | None:
        """The register bytes, or None after ``retries`` more attempts (timeouts or error statuses)."""
        for _ in range(retries + 1):
            r = self._transact(read_request(reg, length))
            if r is not None and r.data is not None and len(r.data) == length:
                return r.data
        return None

    def write(self, reg: int, data: bytes, retries: int = 2) -> bool:
        for _ in range(retries + 1):
            r = self._transact(write_request(reg, data))
            if r is not None and r.status == WRITE_SUCCESS:
                return True
        return False

    def chip_id(self) -> int | None:
        d = self.read(CHIP_ID, 1)
        return None if d is None else d[0]

    def calibration(self) -> tuple[int, int, int, int] | None:
        """(sys, gyr, acc, mag), each 0..3."""
        d = self.read(CALIB_STAT, 1)
        if d is None:
            return None
        c = d[0]
        return (c >> 6) & 3, (c >> 4) & 3, (c >> 2) & 3, c & 3

    def set_mode(self, mode: int) -> bool:
        ok = self.write(OPR_MODE, bytes((mode,)))
        time.sleep(0.02)  # the datasheet's 7..19 ms switching time
        return ok

    def motion(self) -> Motion | None:
        d = self.read(GYR_DATA, 12, retries=0)
        return None if d is None else decode_motion(d)


class ImuLink(Wire[Motion]):
    """The BNO055 link: checked when opened, polled at ``rate_hz`` (the drive 50 Hz, preflight 20 Hz) once started.

    ``mode_ok`` says whether the chip took the operating mode (:meth:`require_mode` refuses it if not).
    """

    name = "imu"

    def __init__(self, device: str, clock: Callable[[], float] = time.monotonic, rate_hz: float = 50.0,
                 mode: int = MODE_IMU, baud: int = BAUD, where: str = "imu_port") -> None:
        from av4ev_cli.serial_port import open_serial

        super().__init__(clock)
        self.where, self.period_s = where, 1.0 / rate_hz
        self.port = open_serial(device, baud, where, timeout_s=0.01, write_timeout_s=0.1)
        self.dev = Bno055(self.port)
        self._port_lock = threading.Lock()  # one transaction at a time: the polls and read_calibration
        try:
            cid = self.dev.chip_id()
            if cid != CHIP_ID_VALUE:
                raise InputError("no answer from the BNO055 (chip id register)" if cid is None else
                                 f"chip id 0x{cid:02X}, a BNO055 reads 0xA0", where)
            self.mode_ok = self.dev.set_mode(mode)
        except BaseException:
            self.port.close()
            raise

    def require_mode(self) -> None:
        """InputError unless the chip accepted the operating mode (the drive needs it; preflight only warns)."""
        if not self.mode_ok:
            raise InputError("the BNO055 did not accept the operating mode", self.where)

    def read_calibration(self) -> tuple[int, int, int, int] | None:
        """CALIB_STAT now: (sys, gyr, acc, mag), each 0..3; None without an answer."""
        with self._port_lock:
            return self.dev.calibration()

    def _poll(self) -> Motion | None:
        with self._port_lock:
            timeouts, errors = self.dev.timeouts, self.dev.errors
            m = self.dev.motion()
            lost, failed = self.dev.timeouts - timeouts, self.dev.errors - errors
        if lost:
            self._count("timeouts", lost)
        if failed:
            self._count("error_statuses", failed)
        return m

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self.stopping:
            try:
                m = self._poll()
            except Exception as exc:  # the port went away: samples stop, the heading goes stale
                self._failed(exc)
                m = None
                self.wait(LOST_PAUSE_S)
            if m is not None:
                self._publish(self.clock(), m)
            else:
                self._bad()
            next_t += self.period_s
            wait = next_t - time.monotonic()
            if wait > 0:
                self.wait(wait)
            else:
                next_t = time.monotonic()

    def _release(self) -> None:
        self.port.close()
