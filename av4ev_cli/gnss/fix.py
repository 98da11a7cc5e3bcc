"""One GNSS fix, and the single fix-quality scale every source is mapped onto.

Positions are WGS84: latitude/longitude in degrees, altitude in metres above the WGS84
ellipsoid (height above ellipsoid, HAE), the one datum of the project (docs/files.md):
GGA's altitude above mean sea level plus its geoid separation (field 11), gpsd's
``altHAE``. A source that gives no ellipsoidal height gives no altitude (None), never
a height in another datum.

``sigma_source`` says where the horizontal sigma came from: ``receiver`` (the receiver's
own error statistics: NMEA GST, gpsd's GST report, a bag's known covariance) or
``estimate`` (a figure made without them: gpsd's ``eph`` from the HDOP, a bag's
approximated covariance).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class FixQuality(IntEnum):
    """Normalised fix quality, ordered: a larger value is a better fix."""

    NONE = 0
    GPS = 1  # autonomous (standalone) fix
    DGPS = 2  # code differential (SBAS, DGPS, PPS)
    RTK_FLOAT = 3
    RTK_FIXED = 4

    @property
    def label(self) -> str:
        """The name used on the command line and in files: none, gps, dgps, rtk-float, rtk-fixed."""
        return self.name.lower().replace("_", "-")

    @classmethod
    def parse(cls, text: str) -> FixQuality:
        """``rtk-fixed`` / ``rtk_fixed`` / ``RTK-FIXED`` -> FixQuality; ValueError otherwise."""
        key = str(text).strip().upper().replace("-", "_")
        if key not in cls.__members__:
            raise ValueError(text)
        return cls[key]


# NMEA GGA field 6: 0 invalid, 1 GPS, 2 DGPS, 3 PPS, 4 RTK fixed, 5 RTK float,
# 6 estimated (dead reckoning), 7 manual input, 8 simulation. Dead reckoning,
# manual and simulated positions are not measurements of where the kart is.
_GGA = {0: FixQuality.NONE, 1: FixQuality.GPS, 2: FixQuality.DGPS, 3: FixQuality.DGPS,
        4: FixQuality.RTK_FIXED, 5: FixQuality.RTK_FLOAT, 6: FixQuality.NONE, 7: FixQuality.NONE,
        8: FixQuality.NONE}

# NMEA 2.3+ RMC/GNS mode indicator (used when an epoch has no GGA).
_MODE = {"A": FixQuality.GPS, "D": FixQuality.DGPS, "P": FixQuality.DGPS, "R": FixQuality.RTK_FIXED,
         "F": FixQuality.RTK_FLOAT}

# gpsd TPV "status" (with mode >= 2): 0 unknown, 1 normal, 2 DGPS, 3 RTK fixed,
# 4 RTK float, 5 dead reckoning, 6 GNSS + dead reckoning, 7 time only (surveyed),
# 8 simulated, 9 P(Y).
_GPSD_STATUS = {0: FixQuality.GPS, 1: FixQuality.GPS, 2: FixQuality.DGPS, 3: FixQuality.RTK_FIXED,
                4: FixQuality.RTK_FLOAT, 5: FixQuality.NONE, 6: FixQuality.GPS, 7: FixQuality.NONE,
                8: FixQuality.NONE, 9: FixQuality.GPS}

SIGMA_RECEIVER = "receiver"  # the receiver's own error statistics (GST)
SIGMA_ESTIMATE = "estimate"  # an estimate made without them (gpsd's eph from the HDOP)

RTK_FIXED_SIGMA_M = 0.05  # a GBAS/unknown-type fix this good is taken as RTK fixed
RTK_FLOAT_SIGMA_M = 0.5


def quality_from_gga(q: int | None) -> FixQuality:
    """GGA quality indicator (0-8) -> FixQuality (unknown values -> NONE)."""
    return _GGA.get(q, FixQuality.NONE) if q is not None else FixQuality.NONE


def quality_from_rmc_mode(mode: str | None) -> FixQuality:
    """RMC/GNS mode indicator letter -> FixQuality (N, E, M, S and unknown -> NONE)."""
    return _MODE.get((mode or "").strip()[:1].upper(), FixQuality.NONE)


def quality_from_gpsd(mode: int | None, status: int | None) -> FixQuality:
    """gpsd TPV ``mode`` (0 unknown, 1 no fix, 2 2D, 3 3D) and ``status`` -> FixQuality."""
    if mode is None or mode < 2:
        return FixQuality.NONE
    if status is None:
        return FixQuality.GPS
    return _GPSD_STATUS.get(status, FixQuality.GPS)


def quality_from_sigma(sigma_m: float | None) -> FixQuality:
    """Quality implied by a horizontal sigma, for sources without a fix type."""
    if sigma_m is None or not math.isfinite(sigma_m):
        return FixQuality.GPS
    if sigma_m <= RTK_FIXED_SIGMA_M:
        return FixQuality.RTK_FIXED
    if sigma_m <= RTK_FLOAT_SIGMA_M:
        return FixQuality.RTK_FLOAT
    if sigma_m <= 2.0:
        return FixQuality.DGPS
    return FixQuality.GPS


def quality_from_navsatfix(status: int, sigma_m: float | None) -> FixQuality:
    """ROS ``sensor_msgs/NavSatStatus.status`` (-1 none, 0 fix, 1 SBAS, 2 GBAS) -> FixQuality.

    ROS drivers (u-blox, Septentrio) report any RTK solution as GBAS_FIX; it is taken
    as RTK fixed when the covariance says sigma <= 5 cm, otherwise RTK float.
    """
    if status < 0:
        return FixQuality.NONE
    if status == 0:
        return FixQuality.GPS
    if status == 1:
        return FixQuality.DGPS
    if sigma_m is not None and math.isfinite(sigma_m) and sigma_m <= RTK_FIXED_SIGMA_M:
        return FixQuality.RTK_FIXED
    return FixQuality.RTK_FLOAT


@dataclass(frozen=True)
class Fix:
    """One position solution.

    ``time_s`` is UTC seconds on a clock that only needs to be monotonic within one
    stream: UNIX time for gpsd and bags; for NMEA (whose GGA has no date) seconds
    since midnight UTC of the stream's first day. Only differences are used.
    ``sigma_m`` is the horizontal 1-sigma error in metres when the source gives one, and
    ``sigma_source`` where it came from (:data:`SIGMA_RECEIVER` or :data:`SIGMA_ESTIMATE`).
    ``alt_m`` is metres above the WGS84 ellipsoid, None when unknown.
    ``lat_deg``/``lon_deg`` are None when the receiver sent empty fields.
    """

    time_s: float | None
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None
    quality: FixQuality
    sats: int | None = None
    hdop: float | None = None
    sigma_m: float | None = None
    speed_mps: float | None = None
    course_deg: float | None = None
    utc: str | None = None  # ISO 8601 (or hh:mm:ss.sss without a date), for the CSV
    diff_age_s: float | None = None  # age of the corrections the receiver used (GGA field 13, gpsd dgpsAge)
    sigma_source: str | None = None  # SIGMA_RECEIVER or SIGMA_ESTIMATE; None without a sigma

    @property
    def sigma_is_estimate(self) -> bool:
        """True when the sigma is an estimate, not the receiver's own error statistics."""
        return self.sigma_m is not None and self.sigma_source == SIGMA_ESTIMATE

    @property
    def has_position(self) -> bool:
        """True for finite lat/lon within range (never an empty field read as 0)."""
        lat, lon = self.lat_deg, self.lon_deg
        return (lat is not None and lon is not None and math.isfinite(lat) and math.isfinite(lon)
                and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0)
