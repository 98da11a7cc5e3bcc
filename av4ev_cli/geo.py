"""WGS84 <-> local metric frame, and heading conventions.

Local frame: ENU about an origin, x east, y north, z up, metres. Heights are metres above the
WGS84 ellipsoid (what pymap3d's ENU expects), the project's one datum (docs/files.md).
Yaw: radians, counter-clockwise from east (+x). The TUM trajectory format's
``psi`` is measured from north (+y), counter-clockwise: ``psi = yaw - pi/2``.

Two projections:

* ``enu`` (default): geodetic to ENU on the WGS84 ellipsoid, via pymap3d.
* ``equirectangular``: the AV4EV paper's method, kept for compatibility with the
  original ROS 2 stack: ``x = r*cos(lat0)*(lon - lon0)``, ``y = r*(lat - lat0)``,
  ``r = 6371 km``. The paper writes ``x = r*cos(lat)*lon`` with each point's own
  latitude and the origin left implicit; measured from the reference point with
  ``cos(lat0)`` as here is the form that round-trips exactly.

All functions are vectorised over numpy arrays (or take scalars).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from av4ev_cli import parse
from av4ev_cli.errors import InputError

EARTH_RADIUS_M = 6_371_000.0  # mean Earth radius used by the paper's projection
Projection = Literal["enu", "equirectangular"]
PROJECTIONS: tuple[str, ...] = ("enu", "equirectangular")


def lat_lon_error(lat_deg: np.ndarray | float, lon_deg: np.ndarray | float) -> tuple[int, str] | None:
    """The first (index, reason) where latitude/longitude are not finite or out of range, else None.

    The one latitude/longitude range check: [-90, 90] and [-180, 180] degrees.
    """
    lat = np.atleast_1d(np.asarray(lat_deg, dtype=float))
    lon = np.atleast_1d(np.asarray(lon_deg, dtype=float))
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0))
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    la, lo = float(lat[i]), float(lon[i])
    if not (math.isfinite(la) and math.isfinite(lo)):
        return i, f"latitude/longitude must be finite numbers, got {la}, {lo}"
    if abs(la) > 90.0:
        return i, f"latitude must be within [-90, 90] degrees, got {la}"
    return i, f"longitude must be within [-180, 180] degrees, got {lo}"


@dataclass(frozen=True)
class Origin:
    """Reference point of a local frame: WGS84 latitude/longitude in degrees, altitude in metres above
    the WGS84 ellipsoid, or None when it is not known (never a made-up 0).

    The one origin type of the project (track files, the recorder, importers). In files it is
    written ``{lat: .., lon: .., alt: ..}``, ``alt`` left out when unknown (:meth:`from_mapping`,
    :meth:`as_mapping`). The altitude moves only the local z: x and y do not depend on it.
    """

    lat_deg: float
    lon_deg: float
    alt_m: float | None = None

    @property
    def height_m(self) -> float:
        """The altitude for the frame's arithmetic: ``alt_m``, 0 when unknown (it moves only z)."""
        return 0.0 if self.alt_m is None else self.alt_m

    def with_altitude(self, alt_m: float | None) -> Origin:
        """The same point with ``alt_m`` (m above the ellipsoid) where its own is unknown."""
        if self.alt_m is not None or alt_m is None:
            return self
        return Origin(self.lat_deg, self.lon_deg, alt_m)

    def __post_init__(self) -> None:
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise InputError(f"origin altitude must be a finite number, got {self.alt_m}")
        bad = lat_lon_error(self.lat_deg, self.lon_deg)
        if bad is not None:
            raise InputError(f"origin {bad[1]}")

    @classmethod
    def from_mapping(cls, data: Any) -> Origin:
        """An Origin from a file's ``{lat, lon[, alt]}`` mapping (numbers only); ValueError naming the key."""
        if isinstance(data, Origin):
            return data
        if not isinstance(data, Mapping):
            raise ValueError(f"must be a mapping {{lat: .., lon: .., alt: ..}}, got {type(data).__name__}")
        extra = sorted(set(map(str, data)) - {"lat", "lon", "alt"})
        if extra:
            raise ValueError(f"unknown field {extra[0]!r} (expected lat, lon, alt)")
        vals: list[float | None] = []
        for key in ("lat", "lon", "alt"):
            if key not in data:
                if key == "alt":  # unknown: left out, never a made-up 0
                    vals.append(None)
                    continue
                raise ValueError(f"{key}: required field is missing")
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"{key}: must be a number, got {v!r}")
            try:
                vals.append(float(v))
            except OverflowError:
                raise ValueError(f"{key}: must be a number of degrees or metres, got a {len(str(v))}-digit "
                                 "number") from None
        lat, lon, alt = vals
        assert lat is not None and lon is not None
        if alt is not None and (not math.isfinite(alt) or abs(alt) > 1e6):
            raise ValueError(f"alt: must be a finite number of metres (|alt| ≤ 1e6), got {alt}")
        bad = lat_lon_error(lat, lon)
        if bad is not None:
            if bad[1].startswith("latitude/longitude"):  # not finite: name the one that is not
                key = "lat" if not math.isfinite(lat) else "lon"
            else:
                key = "lat" if bad[1].startswith("latitude must") else "lon"
            raise ValueError(f"{key}: {bad[1].split(' ', 1)[1]}")
        try:
            return cls(lat, lon, alt)
        except InputError as exc:
            raise ValueError(exc.detail.removeprefix("origin ")) from None

    def as_mapping(self) -> dict[str, float | None]:
        """``{lat, lon, alt}`` as in the JSON summaries (``alt`` None when unknown; files leave it out)."""
        return {"lat": self.lat_deg, "lon": self.lon_deg, "alt": self.alt_m}


def parse_origin(text: str, where: str = "origin") -> Origin:
    """Parse ``LAT,LON[,ALT]`` (degrees, metres above the WGS84 ellipsoid; no ALT: unknown). InputError if
    malformed."""
    vals = parse.numbers(text, where, "LAT,LON[,ALT] in degrees and metres", (2, 3))
    try:
        return Origin(vals[0], vals[1], vals[2] if len(vals) == 3 else None)
    except InputError as exc:
        raise InputError(exc.detail.removeprefix("origin "), where) from None


def parse_xy(text: str, where: str) -> tuple[float, float]:
    """Parse ``X,Y`` in metres. InputError if malformed."""
    return parse.pair(text, where, "X,Y in metres")


def _check_projection(projection: str) -> None:
    if projection not in PROJECTIONS:
        raise InputError(f"unknown projection {projection!r}, expected one of {', '.join(PROJECTIONS)}")


def _float_arrays(a: np.ndarray | float, b: np.ndarray | float,
                  c: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(c, dtype=float)


def geodetic_to_local(
    lat_deg: np.ndarray | float,
    lon_deg: np.ndarray | float,
    alt_m: np.ndarray | float,
    origin: Origin,
    projection: Projection = "enu",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """WGS84 (deg, deg, m) to local (x east, y north, z up) metres about ``origin``."""
    _check_projection(projection)
    lat, lon, alt = _float_arrays(lat_deg, lon_deg, alt_m)
    if projection == "enu":
        import pymap3d

        return _float_arrays(*pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.height_m))
    lat0 = math.radians(origin.lat_deg)
    dlon = np.radians(lon - origin.lon_deg)
    dlon = (dlon + np.pi) % (2 * np.pi) - np.pi  # across the antimeridian
    x = EARTH_RADIUS_M * math.cos(lat0) * dlon
    y = EARTH_RADIUS_M * np.radians(lat - origin.lat_deg)
    return x, y, alt - origin.height_m


def local_to_geodetic(
    x_m: np.ndarray | float,
    y_m: np.ndarray | float,
    z_m: np.ndarray | float,
    origin: Origin,
    projection: Projection = "enu",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local (x east, y north, z up) metres about ``origin`` to WGS84 (deg, deg, m)."""
    _check_projection(projection)
    x, y, z = _float_arrays(x_m, y_m, z_m)
    if projection == "enu":
        import pymap3d

        return _float_arrays(*pymap3d.enu2geodetic(x, y, z, origin.lat_deg, origin.lon_deg, origin.height_m))
    lat0 = math.radians(origin.lat_deg)
    lat = origin.lat_deg + np.degrees(y / EARTH_RADIUS_M)
    lon = origin.lon_deg + np.degrees(x / (EARTH_RADIUS_M * math.cos(lat0)))
    lon = (lon + 180.0) % 360.0 - 180.0
    return lat, lon, z + origin.height_m


def wrap_pi(angle_rad: float) -> float:
    """One angle wrapped to (-pi, pi], radians (the scalar twin of :func:`wrap_angle`)."""
    w = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def yaw_to_tum_psi(yaw_rad: np.ndarray | float) -> np.ndarray:
    """Yaw (CCW from east) to TUM ``psi`` (CCW from north), wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(yaw_rad, dtype=float) - np.pi / 2)


def tum_psi_to_yaw(psi_rad: np.ndarray | float) -> np.ndarray:
    """TUM ``psi`` (CCW from north) to yaw (CCW from east), wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(psi_rad, dtype=float) + np.pi / 2)
