"""An SLCAN (Lawicel) USB-CAN adapter in software: ASCII commands on a pty, frames on a python-can bus.

What python-can's ``slcan`` interface (and CANable-style firmware) speak: commands end in CR;
the adapter answers CR for OK and BEL for an error.

* ``S0``..``S8`` bitrate (10k..1M), ``sXXYY`` BTR registers, ``O`` open, ``L`` open listen-only,
  ``C`` close, ``V``/``v``/``N``/``F`` version, hardware version, serial number, status flags;
* ``tIIILDD..`` / ``TIIIIIIIILDD..`` send a standard / extended frame (answered ``z``/``Z``),
  ``rIIIL`` / ``RIIIIIIIIL`` remote frames;
* received frames go out as ``tIIILDD..\\r`` while the channel is open.

If the bitrate set differs from the bus's, nothing passes either way, as on a real bus.
Garbage is answered with BEL and counted, never raised. SLCAN carries no error frames.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

BITRATES = {"S0": 10000, "S1": 20000, "S2": 50000, "S3": 100000, "S4": 125000, "S5": 250000, "S6": 500000,
            "S7": 750000, "S8": 1000000, "S9": 83300}
OK, ERROR = b"\r", b"\a"
MAX_LINE = 64
_HEX = set(b"0123456789abcdefABCDEF")


@dataclass
class SlcanStats:
    commands: int = 0
    bad_commands: int = 0
    frames_in: int = 0  # laptop -> bus
    frames_out: int = 0  # bus -> laptop
    dropped_out: int = 0  # not sent: channel closed, bitrate mismatch or the pty full


class SlcanAdapter:
    """One adapter: ``master_fd`` is the pty side the adapter owns, ``bus`` a python-can bus it bridges to."""

    def __init__(self, master_fd: int, bus: Any, bus_bitrate: int = 50000,
                 flush: Callable[[], int] | None = None) -> None:
        self.fd = master_fd
        self._flush = flush  # drops what no one read from the pty (see kart.drop_backlog)
        self.bus = bus
        self.bus_bitrate = bus_bitrate
        self.bitrate: int | None = None
        self.is_open = False
        self.listen_only = False
        self.stats = SlcanStats()
        self._buf = bytearray()

    @property
    def in_sync(self) -> bool:
        """Open, and at the bus's bitrate (a custom BTR is taken as the bus's bitrate)."""
        return self.is_open and (self.bitrate is None or self.bitrate == self.bus_bitrate)

    def poll(self) -> None:
        """Serve the pty: read commands, answer them, then forward what the bus received."""
        self._read_commands()
        self._forward()

    def _read_commands(self) -> None:
        while True:
            try:
                data = os.read(self.fd, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # EIO: no one has the other side open
                return
            if not data:
                return
            self._buf += data
            while True:
                i = self._buf.find(b"\r")
                if i < 0:
                    if len(self._buf) > MAX_LINE:  # a line that never ends: garbage
                        self.stats.bad_commands += 1
                        self._buf.clear()
                        self._reply(ERROR)
                    break
                line = bytes(self._buf[:i]).lstrip(b"\n")
                del self._buf[: i + 1]
                self._reply(self.handle(line))

    def _reply(self, data: bytes) -> bool:
        try:
            os.write(self.fd, data)
            return True
        except (BlockingIOError, InterruptedError, OSError):
            return False

    def handle(self, line: bytes) -> bytes:
        """The answer to one command line (without its CR)."""
        self.stats.commands += 1
        try:
            text = line.decode("ascii")
        except UnicodeDecodeError:
            text = ""
        if not text:
            return OK if not line else self._bad()
        c = text[0]
        if text in BITRATES:
            if self.is_open:
                return self._bad()
            self.bitrate = BITRATES[text]
            return OK
        if c == "s" and len(text) == 5 and all(ch in _HEX for ch in line[1:]):
            self.bitrate = None  # custom timing: assume it matches the bus
            return OK
        if text in ("O", "L"):
            self.is_open, self.listen_only = True, text == "L"
            return OK
        if text == "C":
            self.is_open = False
            return OK
        if text == "V":
            return b"V1013\r"
        if text == "v":
            return b"vAV4E\r"
        if text == "N":
            return b"NAV4E\r"
        if text == "F":
            return b"F00\r"
        if c in "tTrR":
            return self._send(text)
        if c == "Z" and text[1:] in ("0", "1"):
            return OK
        return self._bad()

    def _bad(self) -> bytes:
        self.stats.bad_commands += 1
        return ERROR

    def _send(self, text: str) -> bytes:
        import can

        ext = text[0] in "TR"
        remote = text[0] in "rR"
        n_id = 8 if ext else 3
        head = text[1 : 1 + n_id]
        if len(text) < 2 + n_id or not all(ch in "0123456789abcdefABCDEF" for ch in head) or not text[1 + n_id].isdigit():
            return self._bad()
        fid = int(head, 16)
        dlc = int(text[1 + n_id])
        payload = text[2 + n_id :]
        if dlc > 8 or fid > (0x1FFFFFFF if ext else 0x7FF):
            return self._bad()
        if remote:
            data = b""
        else:
            if len(payload) != 2 * dlc or not all(ch in "0123456789abcdefABCDEF" for ch in payload):
                return self._bad()
            data = bytes.fromhex(payload)
        if not self.is_open or self.listen_only:
            return self._bad()
        if self.in_sync:
            try:
                self.bus.send(can.Message(arbitration_id=fid, is_extended_id=ext, is_remote_frame=remote, dlc=dlc,
                                          data=data))
                self.stats.frames_in += 1
            except can.CanError:
                return self._bad()
        return b"Z\r" if ext else b"z\r"

    def _forward(self) -> None:
        while True:
            msg = self.bus.recv(0.0)
            if msg is None:
                return
            if msg.is_error_frame or not self.in_sync:
                self.stats.dropped_out += 1
                continue
            if self._flush is not None and self._flush():
                self.stats.dropped_out += 1
            if self._reply(encode_frame(msg)):
                self.stats.frames_out += 1
            else:
                self.stats.dropped_out += 1


def encode_frame(msg: Any) -> bytes:
    """The SLCAN line of a received frame."""
    data = bytes(msg.data)
    if msg.is_remote_frame:
        head = f"R{msg.arbitration_id:08X}" if msg.is_extended_id else f"r{msg.arbitration_id:03X}"
        return f"{head}{msg.dlc}\r".encode()
    head = f"T{msg.arbitration_id:08X}" if msg.is_extended_id else f"t{msg.arbitration_id:03X}"
    return f"{head}{len(data)}{data.hex().upper()}\r".encode()
