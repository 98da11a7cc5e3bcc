"""NMEA 0183 stream parser: bytes in (any chunking), merged fixes out.

Framing finds ``$....*hh`` sentences of printable ASCII in the byte stream, so
binary packets (u-blox UBX, RTCM) mixed into the stream, comment lines (``#``),
truncated and over-long lines are skipped; pynmea2 parses the sentences and
checks their checksums. GGA (quality, satellites, HDOP, altitude), RMC (speed,
course, date) and GST (sigma, ``sigma_source`` "receiver") with the same UTC time form one epoch; an epoch
is emitted when the next one starts or when :meth:`NmeaStreamParser.flush` is
called (end of file, or the line going quiet). Any talker (GP, GN, GL, BD, ...)
is accepted. Empty latitude/longitude fields give a fix without a position,
never (0, 0).

Altitude: metres above the WGS84 ellipsoid, GGA's altitude above mean sea level (field 9)
plus its geoid separation (field 11; 10 and 12 are their units, "M"). A GGA that leaves the
geoid separation empty gives no altitude: its height is in a datum the parser cannot convert.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field

import pynmea2

from av4ev_cli.gnss.fix import SIGMA_RECEIVER, Fix, FixQuality, quality_from_gga, quality_from_rmc_mode

MAX_SENTENCE_CHARS = 256  # longer "sentences" are garbage (NMEA allows 82)
MAX_PENDING_BYTES = 4096  # an unterminated line longer than this is dropped
KNOT_MPS = 1852.0 / 3600.0
_SENTENCE = re.compile(rb"\$([\x20-\x23\x25-\x29\x2b-\x7e]{5,%d})\*([0-9A-Fa-f]{2})" % MAX_SENTENCE_CHARS)
_LINE_END = re.compile(rb"[\r\n]")
WANTED = frozenset({"GGA", "RMC", "GST"})


@dataclass
class ParserStats:
    """What the parser saw: sentences by outcome, bytes skipped, comment lines."""

    sentences: int = 0  # framed $...*hh sentences
    used: Counter = field(default_factory=Counter)  # parsed GGA/RMC/GST by type
    other: int = 0  # valid-looking sentences of other types (GSV, VTG, ...)
    bad_checksum: int = 0
    unparsable: int = 0
    comments: int = 0
    skipped_bytes: int = 0  # bytes outside any sentence (binary, noise, truncated lines)
    epochs: int = 0
    bytes_in: int = 0  # bytes fed

    def no_valid_nmea(self) -> str | None:
        """Why the stream gave no fix at all (None once it gave one): what was found instead."""
        if self.epochs:
            return None
        if not self.bytes_in:
            return "no valid NMEA was found: the input was empty"
        return (f"no valid NMEA was found in {self.bytes_in} bytes: {self.sentences} sentence(s), "
                f"{self.bad_checksum} with a bad checksum, {self.unparsable} unparsable, {self.other} of other "
                f"types; {self.skipped_bytes} bytes skipped outside sentences")

    def as_dict(self) -> dict[str, int]:
        return {"sentences": self.sentences, "gga": self.used["GGA"], "rmc": self.used["RMC"],
                "gst": self.used["GST"], "other": self.other, "bad_checksum": self.bad_checksum,
                "unparsable": self.unparsable, "comments": self.comments,
                "skipped_bytes": self.skipped_bytes, "epochs": self.epochs, "bytes": self.bytes_in}


def _f(text: object) -> float | None:
    """Float of a field, None when empty or not a finite number."""
    try:
        v = float(str(text))
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _i(text: object) -> int | None:
    v = _f(text)
    return int(v) if v is not None and v == int(v) else None


def _latlon(value: str, hemi: str, degree_digits: int) -> float | None:
    """``ddmm.mmmm`` + N/S (or ``dddmm.mmmm`` + E/W) -> signed degrees; None if empty/bad."""
    value, hemi = (value or "").strip(), (hemi or "").strip().upper()
    if not value or hemi not in ("N", "S", "E", "W") or "." not in value:
        return None
    head = value.split(".")[0]
    if len(head) != degree_digits + 2 or not head.isdigit():
        return None
    deg, minutes = _f(value[:degree_digits]), _f(value[degree_digits:])
    if deg is None or minutes is None or not 0.0 <= minutes < 60.0:
        return None
    out = deg + minutes / 60.0
    return -out if hemi in ("S", "W") else out


def _time_of_day(text: str) -> float | None:
    """``hhmmss[.sss]`` -> seconds since midnight; None if empty or malformed."""
    text = (text or "").strip()
    if len(text) < 6 or not text[:6].isdigit():
        return None
    h, m, s = int(text[:2]), int(text[2:4]), _f(text[4:])
    if s is None or h > 23 or m > 59 or not 0.0 <= s < 61.0:
        return None
    return h * 3600.0 + m * 60.0 + s


def _date(text: str) -> dt.date | None:
    text = (text or "").strip()
    if len(text) != 6 or not text.isdigit():
        return None
    try:
        return dt.date(2000 + int(text[4:]), int(text[2:4]), int(text[:2]))
    except ValueError:
        return None


@dataclass
class _Epoch:
    key: str  # the raw UTC time field
    tod_s: float | None
    gga: pynmea2.NMEASentence | None = None
    rmc: pynmea2.NMEASentence | None = None
    gst: pynmea2.NMEASentence | None = None


class NmeaStreamParser:
    """Incremental parser. ``feed(chunk)`` yields the fixes completed by that chunk."""

    def __init__(self) -> None:
        self.stats = ParserStats()
        self._buf = b""
        self._epoch: _Epoch | None = None
        self._date: dt.date | None = None
        self._day = 0  # midnight rollovers when no date is known
        self._last_tod: float | None = None

    # --- framing ------------------------------------------------------
    def feed(self, chunk: bytes) -> Iterator[Fix]:
        """Parse a chunk of bytes; yields fixes of the epochs it completes."""
        if not chunk:
            return
        self.stats.bytes_in += len(chunk)
        chunk = bytes(chunk)
        # the pending bytes hold no line end, so only the new chunk is searched (small reads stay linear)
        cut = max(chunk.rfind(b"\n"), chunk.rfind(b"\r")) + 1
        if cut:
            body, self._buf = self._buf + chunk[:cut], chunk[cut:]
        else:
            body, self._buf = b"", self._buf + chunk
        if len(self._buf) > MAX_PENDING_BYTES:  # a "line" that never ends: keep only a possible sentence start
            keep = self._buf[-(MAX_SENTENCE_CHARS + 4):]
            self.stats.skipped_bytes += len(self._buf) - len(keep)
            self._buf = keep
        for line in _LINE_END.split(body):
            yield from self._line(line)

    def flush(self) -> Iterator[Fix]:
        """End of input (or a quiet line): parse what is buffered and emit the pending epoch."""
        if self._buf:
            rest, self._buf = self._buf, b""
            yield from self._line(rest)
        yield from self._finish_epoch()

    def _line(self, line: bytes) -> Iterator[Fix]:
        if not line:
            return
        if line.startswith(b"#") and b"$" not in line:
            self.stats.comments += 1
            return
        pos = 0
        for m in _SENTENCE.finditer(line):
            self.stats.skipped_bytes += m.start() - pos
            pos = m.end()
            yield from self._sentence(m.group(0).decode("ascii"), m.group(1))
        self.stats.skipped_bytes += len(line) - pos

    # --- sentences ----------------------------------------------------
    def _sentence(self, text: str, body: bytes) -> Iterator[Fix]:
        self.stats.sentences += 1
        kind = body[2:5].decode("ascii", "replace") if not body.startswith(b"P") else ""
        if kind not in WANTED:
            self.stats.other += 1
            return
        try:
            msg = pynmea2.parse(text, check=True)
        except pynmea2.ChecksumError:
            self.stats.bad_checksum += 1
            return
        except Exception:  # pynmea2 raises ParseError, ValueError, TypeError...
            self.stats.unparsable += 1
            return
        self.stats.used[kind] += 1
        key = _field(msg, 0).strip()
        if self._epoch is not None and key != self._epoch.key:
            yield from self._finish_epoch()
        if self._epoch is None:
            self._epoch = _Epoch(key, _time_of_day(key))
        ep = self._epoch
        if kind == "GGA":
            if ep.gga is not None:  # two GGA with the same (or empty) time: two epochs
                yield from self._finish_epoch()
                self._epoch = ep = _Epoch(key, _time_of_day(key))
            ep.gga = msg
        elif kind == "RMC":
            ep.rmc = msg
        else:
            ep.gst = msg

    def _finish_epoch(self) -> Iterator[Fix]:
        ep, self._epoch = self._epoch, None
        if ep is None or (ep.gga is None and ep.rmc is None):
            return
        fix = self._build(ep)
        if fix is not None:
            self.stats.epochs += 1
            yield fix

    def _time(self, ep: _Epoch) -> tuple[float | None, str | None]:
        if ep.rmc is not None:
            d = _date(_field(ep.rmc, 8))
            if d is not None:
                self._date = d
        tod = ep.tod_s
        if tod is None:
            return None, None
        if self._last_tod is not None and tod < self._last_tod - 43200.0:
            self._day += 1  # past midnight
        self._last_tod = tod
        hms = f"{int(tod // 3600):02d}:{int(tod % 3600 // 60):02d}:{tod % 60:06.3f}"
        utc = f"{self._date.isoformat()}T{hms}Z" if self._date is not None else hms
        return tod + 86400.0 * self._day, utc

    def _build(self, ep: _Epoch) -> Fix | None:
        time_s, utc = self._time(ep)
        lat = lon = alt = hdop = sigma = speed = course = diff_age = None
        sats = None
        quality = FixQuality.NONE
        if ep.gga is not None:
            g = ep.gga
            lat = _latlon(_field(g, 1), _field(g, 2), 2)
            lon = _latlon(_field(g, 3), _field(g, 4), 3)
            quality = quality_from_gga(_i(_field(g, 5)))
            sats = _i(_field(g, 6))
            hdop = _f(_field(g, 7))
            alt = ellipsoidal_height_m(_f(_field(g, 8)), _f(_field(g, 10)))
            diff_age = _f(_field(g, 12))
        if ep.rmc is not None:
            r = ep.rmc
            if ep.gga is None:  # RMC-only receivers: position and mode indicator
                lat = _latlon(_field(r, 2), _field(r, 3), 2)
                lon = _latlon(_field(r, 4), _field(r, 5), 3)
                quality = quality_from_rmc_mode(_field(r, 11)) if _field(r, 11) else FixQuality.GPS
                if _field(r, 1).upper() != "A":
                    quality = FixQuality.NONE
            if _field(r, 1).upper() == "A":
                knots = _f(_field(r, 6))
                speed = knots * KNOT_MPS if knots is not None and knots >= 0 else None
                course = _f(_field(r, 7))
        if ep.gst is not None:
            sd_lat, sd_lon = _f(_field(ep.gst, 5)), _f(_field(ep.gst, 6))
            if sd_lat is not None and sd_lon is not None and sd_lat >= 0 and sd_lon >= 0:
                sigma = math.hypot(sd_lat, sd_lon)
        if lat is None or lon is None:
            lat = lon = None
        return Fix(time_s=time_s, lat_deg=lat, lon_deg=lon, alt_m=alt, quality=quality, sats=sats, hdop=hdop,
                   sigma_m=sigma, speed_mps=speed, course_deg=course, utc=utc,
                   diff_age_s=diff_age if diff_age is not None and diff_age >= 0 else None,
                   sigma_source=SIGMA_RECEIVER if sigma is not None else None)


def ellipsoidal_height_m(alt_msl_m: float | None, geoid_sep_m: float | None) -> float | None:
    """Height above the WGS84 ellipsoid from GGA's altitude above mean sea level and its geoid
    separation (the geoid above the ellipsoid), metres; None when either is missing."""
    if alt_msl_m is None or geoid_sep_m is None:
        return None
    return alt_msl_m + geoid_sep_m


def _field(msg: pynmea2.NMEASentence, i: int) -> str:
    data = getattr(msg, "data", None) or []
    return str(data[i]) if i < len(data) else ""


def parse_bytes(data: bytes, chunk_bytes: int = 65536) -> tuple[list[Fix], ParserStats]:
    """All fixes of a complete byte stream (convenience for tests and tools)."""
    p = NmeaStreamParser()
    out: list[Fix] = []
    for i in range(0, len(data), chunk_bytes):
        out.extend(p.feed(data[i:i + chunk_bytes]))
    out.extend(p.flush())
    return out, p.stats
