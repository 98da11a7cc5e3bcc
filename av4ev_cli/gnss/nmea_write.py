"""Write NMEA 0183 sentences (GGA, RMC, GST, and GSA + GSV when asked) with valid checksums, via pynmea2.

Used by the receiver model in :mod:`av4ev_cli.gnss.receiver_model`, the one simulator.
Heights in are above the WGS84 ellipsoid; GGA carries them as a receiver does: the altitude
above mean sea level (field 9) and the geoid separation (field 11), :data:`GEOID_SEPARATION_M`,
so that altitude + separation gives the height back.
"""

from __future__ import annotations

import datetime as dt
import math

import pynmea2

from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.gnss.nmea import KNOT_MPS

GGA_QUALITY = {FixQuality.NONE: 0, FixQuality.GPS: 1, FixQuality.DGPS: 2, FixQuality.RTK_FLOAT: 5,
               FixQuality.RTK_FIXED: 4}
GEOID_SEPARATION_M = -34.0  # the geoid above the ellipsoid, m: about what geoid models give in Indiana
RMC_MODE = {FixQuality.NONE: "N", FixQuality.GPS: "A", FixQuality.DGPS: "D", FixQuality.RTK_FLOAT: "F",
            FixQuality.RTK_FIXED: "R"}


def _hms(t: dt.datetime) -> str:
    return t.strftime("%H%M%S.") + f"{t.microsecond // 10000:02d}"


def _dm(value_deg: float) -> tuple[int, float]:
    """|value| as whole degrees and minutes rounded to the 8 decimals written (59.999999999 carries over)."""
    a = abs(value_deg)
    d = int(a)
    m = round((a - d) * 60.0, 8)
    if m >= 60.0:
        d, m = d + 1, 0.0
    return d, m


def _lat(lat_deg: float) -> tuple[str, str]:
    d, m = _dm(lat_deg)
    return f"{d:02d}{m:011.8f}", "N" if lat_deg >= 0 else "S"


def _lon(lon_deg: float) -> tuple[str, str]:
    d, m = _dm(lon_deg)
    return f"{d:03d}{m:011.8f}", "E" if lon_deg >= 0 else "W"


def gga(t: dt.datetime, lat_deg: float | None, lon_deg: float | None, alt_m: float, quality: FixQuality,
        sats: int = 12, hdop: float = 0.7, talker: str = "GN", diff_age_s: float | None = None,
        station_id: int | None = None) -> str:
    """A GGA sentence; ``lat_deg=None`` writes the empty no-fix form. ``alt_m``: above the ellipsoid.

    ``diff_age_s`` (age of the differential corrections, s) and ``station_id`` (their reference
    station, 0-4095) fill fields 13 and 14; None leaves them empty (no corrections).
    """
    if lat_deg is None or lon_deg is None:
        pos = ("", "", "", "")
        alt = ""
    else:
        pos = (*_lat(lat_deg), *_lon(lon_deg))
        alt = f"{alt_m - GEOID_SEPARATION_M:.3f}"  # above mean sea level
    q = GGA_QUALITY[quality] if lat_deg is not None else 0
    age = "" if diff_age_s is None else f"{max(0.0, diff_age_s):.1f}"
    sid = "" if station_id is None and diff_age_s is None else f"{station_id or 0:04d}"
    fields = (_hms(t), *pos, str(q), f"{sats:02d}", f"{hdop:.2f}", alt, "M", f"{GEOID_SEPARATION_M:.1f}", "M", age, sid)
    return str(pynmea2.GGA(talker, "GGA", fields))


def rmc(t: dt.datetime, lat_deg: float | None, lon_deg: float | None, speed_mps: float, course_deg: float,
        quality: FixQuality, talker: str = "GN") -> str:
    """An RMC sentence (NMEA 2.3 with mode indicator)."""
    ok = lat_deg is not None and lon_deg is not None and quality > FixQuality.NONE
    pos = (*_lat(lat_deg), *_lon(lon_deg)) if lat_deg is not None and lon_deg is not None else ("", "", "", "")
    fields = (_hms(t), "A" if ok else "V", *pos, f"{speed_mps / KNOT_MPS:.3f}",
              f"{course_deg % 360.0:.2f}", t.strftime("%d%m%y"), "", "", RMC_MODE[quality] if ok else "N")
    return str(pynmea2.RMC(talker, "RMC", fields))


def gst(t: dt.datetime, sd_lat_m: float, sd_lon_m: float, sd_alt_m: float, talker: str = "GN") -> str:
    """A GST sentence with the given 1-sigma errors in metres."""
    rms = math.hypot(sd_lat_m, sd_lon_m)
    fields = (_hms(t), f"{rms:.3f}", f"{max(sd_lat_m, sd_lon_m):.3f}", f"{min(sd_lat_m, sd_lon_m):.3f}", "0.0",
              f"{sd_lat_m:.3f}", f"{sd_lon_m:.3f}", f"{sd_alt_m:.3f}")
    return str(pynmea2.GST(talker, "GST", fields))


MAX_GSA_PRNS = 12  # a GSA sentence lists at most 12 satellites
GPS_PRNS = 16  # satellites beyond these are GLONASS (PRN 65 on), as a multi-constellation receiver has them


def _gsv(talker: str, prns: list[str], first: int) -> list[str]:
    """GSV sentences of ``prns`` in view, four a sentence (made-up elevations and azimuths)."""
    pages = math.ceil(len(prns) / 4)
    out = []
    for page in range(pages):
        view: list[str] = []
        for k, prn in enumerate(prns[4 * page:4 * page + 4], start=first + 4 * page):
            view += [prn, f"{15 + (37 * k) % 70:02d}", f"{(83 * k) % 360:03d}", "42"]
        out.append(str(pynmea2.GSV(talker, "GSV", (str(pages), str(page + 1), f"{len(prns):02d}", *view))))
    return out


def sky(sats: int, hdop: float) -> list[str]:
    """GNGSA (the ``sats`` satellites used and the DOPs, 12 a sentence) and GPGSV/GLGSV (the same
    satellites in view), as a multi-constellation receiver sends them once an epoch; gpsd makes its
    SKY report of them (``uSat`` = ``sats``)."""
    n = max(0, int(sats))
    gps = [f"{2 * i + 1:02d}" for i in range(min(n, GPS_PRNS))]
    glonass = [f"{65 + i:02d}" for i in range(n - len(gps))]
    used = gps + glonass
    dops = (f"{1.6 * hdop:.1f}", f"{hdop:.1f}", f"{1.3 * hdop:.1f}")
    out = []
    for k in range(0, max(1, n), MAX_GSA_PRNS):
        chunk = used[k:k + MAX_GSA_PRNS]
        out.append(str(pynmea2.GSA("GN", "GSA", ("A", "3" if n >= 4 else "1", *chunk,
                                                 *[""] * (MAX_GSA_PRNS - len(chunk)), *dops))))
    return out + _gsv("GP", gps, 0) + _gsv("GL", glonass, len(gps))


def epoch(t: dt.datetime, lat_deg: float | None, lon_deg: float | None, alt_m: float, quality: FixQuality,
          speed_mps: float = 0.0, course_deg: float = 0.0, sigma_m: float | None = None, sats: int = 12,
          hdop: float = 0.7, diff_age_s: float | None = None, station_id: int | None = None,
          with_sky: bool = False) -> bytes:
    """RMC + GGA (+ GST when ``sigma_m`` is given, + GSA/GSV with ``with_sky``) of one epoch, CRLF-terminated;
    ``diff_age_s`` and ``station_id`` go to GGA fields 13 and 14 (see :func:`gga`)."""
    lines = [rmc(t, lat_deg, lon_deg, speed_mps, course_deg, quality),
             gga(t, lat_deg, lon_deg, alt_m, quality, sats, hdop, diff_age_s=diff_age_s, station_id=station_id)]
    if with_sky:
        lines += sky(sats, hdop)
    if sigma_m is not None:
        s = sigma_m / math.sqrt(2.0)
        lines.append(gst(t, s, s, 2.0 * s))
    return ("\r\n".join(lines) + "\r\n").encode("ascii")
