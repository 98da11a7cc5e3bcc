"""The Bosch BNO055 IMU over its UART: the register protocol (requests, responses, the motion registers).

Where the numbers come from: the public Bosch Sensortec datasheet "BNO055 Intelligent 9-axis
absolute orientation sensor" (BST-BNO055-DS000), section 4.7 "UART protocol" and section 4.2
"register map, page 0":

* request: start byte ``0xAA``, then ``0x00`` (write) or ``0x01`` (read), the register address,
  the length (1..128), and for a write the data bytes;
* a read answers ``0xBB``, length, data; a write answers ``0xEE 0x01`` (WRITE_SUCCESS); a failure
  answers ``0xEE`` and a status code (table 4-8: 0x02 READ_FAIL, 0x03 WRITE_FAIL,
  0x04 REGMAP_INVALID_ADDRESS, 0x05 REGMAP_WRITE_DISABLED, 0x06 WRONG_START_BYTE,
  0x07 BUS_OVER_RUN_ERROR, 0x08 MAX_LENGTH_ERROR, 0x09 MIN_LENGTH_ERROR, 0x0A RECEIVE_CHARACTER_TIMEOUT);
* registers: CHIP_ID 0x00 (reads 0xA0), GYR_DATA_X_LSB 0x14 .. GYR_DATA_Z_MSB 0x19, EUL_Heading_LSB
  0x1A, EUL_Roll 0x1C, EUL_Pitch 0x1E (little-endian signed 16 bit), CALIB_STAT 0x35 (sys, gyr, acc,
  mag two bits each), OPR_MODE 0x3D (CONFIGMODE 0x00, IMU 0x08, NDOF 0x0C);
* units after reset (UNIT_SEL 0x00): Euler angles 1 degree = 16 LSB, angular rate 1 dps = 16 LSB;
  heading is 0..360 degrees and grows turning clockwise seen from above; the gyro's z is
  right-handed (positive counter-clockwise seen from above); UART 115200 baud 8N1.

In IMU mode (no magnetometer) the heading is relative to where the chip woke up: an arbitrary
offset that the drive aligns from GNSS (see :mod:`av4ev_cli.drive.kart_pose`). The laptop's reader
is :mod:`av4ev_cli.links.imu_link`; the emulated chip (:mod:`av4ev_cli.emulate.bno055_emulator`)
answers with the same encoding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

START = 0xAA
WRITE = 0x00
READ = 0x01
READ_OK = 0xBB
STATUS = 0xEE
WRITE_SUCCESS = 0x01
STATUS_NAMES = {0x01: "WRITE_SUCCESS", 0x02: "READ_FAIL", 0x03: "WRITE_FAIL", 0x04: "REGMAP_INVALID_ADDRESS",
                0x05: "REGMAP_WRITE_DISABLED", 0x06: "WRONG_START_BYTE", 0x07: "BUS_OVER_RUN_ERROR",
                0x08: "MAX_LENGTH_ERROR", 0x09: "MIN_LENGTH_ERROR", 0x0A: "RECEIVE_CHARACTER_TIMEOUT"}
MAX_LENGTH = 128

CHIP_ID = 0x00
CHIP_ID_VALUE = 0xA0
GYR_DATA = 0x14  # x, y, z: 6 bytes
EUL_DATA = 0x1A  # heading, roll, pitch: 6 bytes
CALIB_STAT = 0x35
OPR_MODE = 0x3D
MODE_CONFIG = 0x00
MODE_IMU = 0x08
MODE_NDOF = 0x0C
LSB_PER_DEG = 16.0  # Euler angles
LSB_PER_DPS = 16.0  # angular rate
BAUD = 115200


def read_request(reg: int, length: int) -> bytes:
    """The bytes asking for ``length`` registers from ``reg``."""
    if not 0 <= reg <= 0x7F or not 1 <= length <= MAX_LENGTH:
        raise ValueError(f"register 0x{reg:02X} length {length} out of range")
    return bytes((START, READ, reg, length))


def write_request(reg: int, data: bytes) -> bytes:
    """The bytes writing ``data`` to the registers from ``reg``."""
    if not 0 <= reg <= 0x7F or not 1 <= len(data) <= MAX_LENGTH:
        raise ValueError(f"register 0x{reg:02X} length {len(data)} out of range")
    return bytes((START, WRITE, reg, len(data))) + bytes(data)


@dataclass(frozen=True)
class Response:
    """A decoded answer: ``data`` for a read, else the ``status`` byte (0x01 = write success)."""

    data: bytes | None
    status: int | None = None

    @property
    def ok(self) -> bool:
        return self.data is not None or self.status == WRITE_SUCCESS

    @property
    def error(self) -> str | None:
        if self.ok:
            return None
        return STATUS_NAMES.get(self.status or 0, f"status 0x{self.status or 0:02X}")


class ResponseDecoder:
    """Bytes in (any chunking), responses out; bytes that start no response are skipped and counted."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0

    def clear(self) -> None:
        self.skipped += len(self._buf)
        self._buf.clear()

    def feed(self, data: bytes) -> list[Response]:
        self._buf += data
        out: list[Response] = []
        b = self._buf
        while b:
            if b[0] == READ_OK:
                if len(b) < 2:
                    break
                n = b[1]
                if not 1 <= n <= MAX_LENGTH:  # not a real length: garbage
                    del b[0]
                    self.skipped += 1
                    continue
                if len(b) < 2 + n:
                    break
                out.append(Response(bytes(b[2:2 + n])))
                del b[:2 + n]
            elif b[0] == STATUS:
                if len(b) < 2:
                    break
                if b[1] not in STATUS_NAMES:
                    del b[0]
                    self.skipped += 1
                    continue
                out.append(Response(None, b[1]))
                del b[:2]
            else:
                del b[0]
                self.skipped += 1
        return out


def s16(lo: int, hi: int) -> int:
    v = lo | (hi << 8)
    return v - 0x10000 if v & 0x8000 else v


@dataclass(frozen=True)
class Motion:
    """One poll: heading (deg, 0..360, clockwise from the chip's zero), roll, pitch (deg) and gyro (dps)."""

    heading_deg: float
    roll_deg: float
    pitch_deg: float
    gyr_dps: tuple[float, float, float]

    @property
    def yaw_rate_radps(self) -> float:
        """Counter-clockwise yaw rate seen from above (the gyro's z), rad/s."""
        return math.radians(self.gyr_dps[2])

    @property
    def relative_yaw_rad(self) -> float:
        """Yaw CCW (rad) about the chip's arbitrary zero: minus the clockwise heading."""
        return -math.radians(self.heading_deg)


def decode_motion(data: bytes) -> Motion:
    """The 12 bytes from GYR_DATA (0x14): gyro x, y, z then heading, roll, pitch."""
    if len(data) != 12:
        raise ValueError(f"expected 12 bytes from 0x14, got {len(data)}")
    v = [s16(data[i], data[i + 1]) for i in range(0, 12, 2)]
    return Motion(v[3] / LSB_PER_DEG, v[4] / LSB_PER_DEG, v[5] / LSB_PER_DEG,
                  (v[0] / LSB_PER_DPS, v[1] / LSB_PER_DPS, v[2] / LSB_PER_DPS))


def encode_motion(heading_deg: float, roll_deg: float, pitch_deg: float,
                  gyr_dps: tuple[float, float, float]) -> bytes:
    """The register bytes 0x14..0x1F for these values (what the chip would hold)."""
    vals = [*(g * LSB_PER_DPS for g in gyr_dps), (heading_deg % 360.0) * LSB_PER_DEG, roll_deg * LSB_PER_DEG,
            pitch_deg * LSB_PER_DEG]
    out = bytearray()
    for v in vals:
        i = max(-32768, min(32767, int(round(v))))
        out += (i & 0xFFFF).to_bytes(2, "little")
    return bytes(out)
