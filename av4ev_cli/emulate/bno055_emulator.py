"""An emulated BNO055 on the UART register protocol of :mod:`av4ev_cli.links.bno055_protocol`.

It answers reads and writes from the kart's yaw (rad, CCW from east) and yaw rate (rad/s): the
heading register holds ``heading_offset_deg - yaw`` in degrees, clockwise, modulo 360, as the chip's
IMU mode gives (an arbitrary zero); the gyro's z holds the yaw rate in dps. Writable registers:
PAGE_ID, UNIT_SEL, OPR_MODE, PWR_MODE, SYS_TRIGGER; writes elsewhere answer REGMAP_WRITE_DISABLED.
A request that does not start with 0xAA answers WRONG_START_BYTE; a length of 0 MIN_LENGTH_ERROR;
an address past the page READ_FAIL / REGMAP_INVALID_ADDRESS.
"""

from __future__ import annotations

import math

from av4ev_cli.links import bno055_protocol as b

WRITABLE = frozenset({0x07, 0x3B, 0x3D, 0x3E, 0x3F})
ERR_START, ERR_ADDRESS, ERR_WRITE_DISABLED, ERR_MIN_LENGTH = 0x06, 0x04, 0x05, 0x09


class Bno055Emulator:
    """``feed(request bytes) -> answer bytes``; set ``yaw_rad``/``yaw_rate_radps`` before each poll."""

    def __init__(self, heading_offset_deg: float = 0.0) -> None:
        self.heading_offset_deg = heading_offset_deg
        self.regs = bytearray(0x80)
        self.regs[b.CHIP_ID] = b.CHIP_ID_VALUE
        self.regs[b.CALIB_STAT] = 0b11110000  # sys 3, gyr 3 (IMU mode needs no magnetometer)
        self.regs[b.OPR_MODE] = b.MODE_CONFIG
        self.yaw_rad = 0.0
        self.yaw_rate_radps = 0.0
        self.requests = 0
        self.silent = False  # no answers at all (a pulled cable)
        self._buf = bytearray()

    def _refresh(self) -> None:
        heading = (self.heading_offset_deg - math.degrees(self.yaw_rad)) % 360.0
        self.regs[b.GYR_DATA:b.GYR_DATA + 12] = b.encode_motion(
            heading, 0.0, 0.0, (0.0, 0.0, math.degrees(self.yaw_rate_radps)))

    def feed(self, data: bytes) -> bytes:
        self._buf += data
        out = bytearray()
        buf = self._buf
        while buf:
            if buf[0] != b.START:
                del buf[0]
                out += bytes((b.STATUS, ERR_START))
                continue
            if len(buf) < 4:
                break
            op, reg, n = buf[1], buf[2], buf[3]
            if op == b.READ:
                del buf[:4]
                self.requests += 1
                if n == 0:
                    out += bytes((b.STATUS, ERR_MIN_LENGTH))
                elif reg + n > len(self.regs):
                    out += bytes((b.STATUS, ERR_ADDRESS))
                else:
                    self._refresh()
                    out += bytes((b.READ_OK, n)) + self.regs[reg:reg + n]
            elif op == b.WRITE:
                if len(buf) < 4 + n:
                    break
                payload = bytes(buf[4:4 + n])
                del buf[:4 + n]
                self.requests += 1
                if n == 0:
                    out += bytes((b.STATUS, ERR_MIN_LENGTH))
                elif any(r not in WRITABLE for r in range(reg, reg + n)):
                    out += bytes((b.STATUS, ERR_WRITE_DISABLED))
                else:
                    self.regs[reg:reg + n] = payload
                    out += bytes((b.STATUS, b.WRITE_SUCCESS))
            else:
                del buf[0]
                out += bytes((b.STATUS, ERR_START))
        return b"" if self.silent else bytes(out)
