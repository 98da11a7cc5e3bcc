"""Opening a serial port (pyserial) with one clear error: the one place the project opens one.

Every device on a UART or USB-serial adapter (the MCS link, the GNSS receiver, the BNO055, an
SLCAN adapter's own port) is opened here, so a wrong device name, a port in use or a missing
permission reads the same everywhere: ``cannot open the serial port /dev/ttyUSB0: ...``.
"""

from __future__ import annotations

import re
from typing import Any

from av4ev_cli.errors import InputError


def serial_errors() -> tuple[type[BaseException], ...]:
    """What pyserial raises for a port that cannot be opened, read or written (gone, busy, bad name)."""
    import serial

    return (serial.SerialException, OSError, ValueError)


def os_reason(exc: BaseException) -> str:
    """The OS's words from pyserial's ``could not open port X: [Errno 2] No such file or directory: 'X'``."""
    text = str(exc)
    if "Inappropriate ioctl" in text:  # a file or device that is not a serial port (/dev/null, a plain file)
        return "not a serial port (it does not take a baud rate)"
    said = re.findall(r"\[Errno \d+\] ([^:\]]+)", text)
    if said:
        return said[-1].strip()
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return text


def open_serial(device: str, baud: int, where: str, *, timeout_s: float | None = 0.05,
                write_timeout_s: float | None = 0.2) -> Any:
    """A ``serial.Serial`` on ``device`` at ``baud`` (8N1), or InputError naming ``where``.

    ``timeout_s``: how long a read waits (0 never waits, None forever); ``write_timeout_s`` the
    same for a write, so a port no one reads cannot block the caller.
    """
    if not isinstance(baud, int) or baud <= 0:
        raise InputError(f"must be > 0, got {baud}", "baud")
    import serial

    try:
        return serial.Serial(device, baud, timeout=timeout_s, write_timeout=write_timeout_s)
    except serial_errors() as exc:
        raise InputError(f"cannot open the serial port {device}: {os_reason(exc)}", where) from None
