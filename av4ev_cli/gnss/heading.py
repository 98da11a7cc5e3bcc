"""Dual-antenna GNSS heading: NMEA HDT and Septentrio's proprietary ``$PSSN,HRP``, in and out.

Both give the heading of the antenna baseline (main -> aux antenna) in degrees clockwise from
true north. The kart's yaw (CCW from east, the frame everywhere else) is

    yaw = 90 deg - heading - heading_offset_deg   (then radians, wrapped)

with ``heading_offset_deg`` the baseline's yaw relative to the vehicle's x (the vehicle file's
``gnss.heading_offset_deg``; +90 when the aux antenna is on the kart's left, -90 on its right).

* HDT: ``$xxHDT,heading,T*hh``, parsed by pynmea2.
* HRP (Septentrio reference guide, "NMEA sentences", PSSN,HRP): ``$PSSN,HRP,hhmmss.ss,ddmmyy,
  heading,roll,pitch,heading_sd,roll_sd,pitch_sd,sats,mode,...*hh``; an empty heading, or mode 0
  (no attitude), is no heading. Parsed here (pynmea2 has no Septentrio sentences), with
  pynmea2's checksum.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass

from av4ev_cli.geo import wrap_pi

_SENTENCE = re.compile(rb"\$([\x20-\x23\x25-\x29\x2b-\x7e]{5,256})\*([0-9A-Fa-f]{2})")


def yaw_from_heading(heading_deg: float, offset_deg: float) -> float:
    """Yaw (rad, CCW from east, wrapped to (-pi, pi]) of the kart from a true heading (deg, CW from north)."""
    return wrap_pi(math.radians(90.0 - heading_deg - offset_deg))


def heading_from_yaw(yaw_rad: float, offset_deg: float) -> float:
    """The true heading (deg, 0..360) a dual-antenna receiver reports for a kart yaw (rad, CCW from east)."""
    return (90.0 - math.degrees(yaw_rad) - offset_deg) % 360.0


@dataclass(frozen=True)
class Heading:
    heading_deg: float  # clockwise from true north
    kind: str  # "HDT" or "HRP"


# ``Heading.kind`` of a heading taken from a gpsd ATT report (:mod:`av4ev_cli.gnss.sources.gpsd`),
# the other kinds being the sentence names "HDT" and "HRP".
GPSD_ATT = "gpsd ATT"


def _checksum(body: bytes) -> int:
    c = 0
    for ch in body:
        c ^= ch
    return c


def hdt(heading_deg: float, talker: str = "GN") -> str:
    import pynmea2

    return str(pynmea2.HDT(talker, "HDT", (f"{heading_deg % 360.0:.3f}", "T")))


def hrp(heading_deg: float, hhmmss: str = "000000.00", ddmmyy: str = "010624") -> str:
    body = f"PSSN,HRP,{hhmmss},{ddmmyy},{heading_deg % 360.0:.3f},0.000,0.000,0.100,,,18,2,,"
    return f"${body}*{_checksum(body.encode('ascii')):02X}"


class HeadingParser:
    """Bytes in (any chunking), headings out; every other sentence and all garbage is skipped."""

    def __init__(self) -> None:
        self._buf = b""
        self.bad = 0

    def feed(self, data: bytes) -> Iterator[Heading]:
        self._buf += data
        cut = max(self._buf.rfind(b"\n"), self._buf.rfind(b"\r")) + 1
        if not cut:
            if len(self._buf) > 4096:
                self._buf = self._buf[-300:]
            return
        body, self._buf = self._buf[:cut], self._buf[cut:]
        for m in _SENTENCE.finditer(body):
            h = self._sentence(m.group(1), m.group(2))
            if h is not None:
                yield h

    def _sentence(self, body: bytes, cs: bytes) -> Heading | None:
        if body[2:5] == b"HDT" and not body.startswith(b"P"):
            import pynmea2

            try:
                s = pynmea2.parse("$" + body.decode("ascii") + "*" + cs.decode("ascii"), check=True)
                v = float(s.heading)
            except (pynmea2.ParseError, ValueError, TypeError, AttributeError):
                self.bad += 1
                return None
            return Heading(v % 360.0, "HDT") if math.isfinite(v) else None
        if body.startswith(b"PSSN,HRP,"):
            if _checksum(body) != int(cs, 16):
                self.bad += 1
                return None
            f = body.decode("ascii").split(",")
            try:
                v = float(f[4])
                mode = int(f[11]) if len(f) > 11 and f[11] else 1
            except (ValueError, IndexError):
                return None  # an empty heading: no attitude yet
            if mode == 0 or not math.isfinite(v):
                return None
            return Heading(v % 360.0, "HRP")
        return None
