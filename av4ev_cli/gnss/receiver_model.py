"""The one GNSS simulator: a receiver model that turns a path in the local frame into real NMEA bytes.

:func:`nmea_stream` writes what a receiver reports: positions in the local ENU frame (x east,
y north, metres about an origin) go through :mod:`av4ev_cli.geo` to WGS84 and out as
GGA/RMC/GST sentences with valid checksums, one epoch at a time. :class:`GnssSensor` is the
receiver model on top of it: RTK noise with a drifting bias, RTK float and plain GPS epochs. Everything
that simulates a receiver goes through them: :func:`simulate` (``record-waypoints --sim``: the
kart stands on the start/finish line for a second, accelerates to ``speed_mps`` and drives one
lap plus ``overrun_m`` along the centre line with a slow lateral weave, ~1 cm RTK-fixed noise
and one RTK float episode of ~15 cm), :func:`loop_stream` (a noise-free circle, for tests and
benchmarks) and the driving simulator's GNSS sensor.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import cast

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin, Projection, local_to_geodetic
from av4ev_cli.gnss import nmea_write
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.polyline import loop
from av4ev_cli.track import Track

SIM_START = dt.datetime(2024, 6, 1, 14, 0, 0, tzinfo=dt.UTC)
LOOP_START = dt.datetime(2024, 6, 1, 12, 0, 0, tzinfo=dt.UTC)


def nmea_stream(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, origin: Origin, *,
                projection: Projection = "enu", z_m: np.ndarray | float = 0.0,
                speed_mps: np.ndarray | float = 0.0, course_deg: np.ndarray | float = 0.0,
                quality: np.ndarray | FixQuality = FixQuality.RTK_FIXED, sigma_m: np.ndarray | float | None = 0.01,
                sats: np.ndarray | int = 12, hdop: np.ndarray | float = 0.7,
                start: dt.datetime = SIM_START, diff_age_s: float | None = None,
                station_id: int | None = None, with_sky: bool = False) -> Iterator[tuple[float, bytes]]:
    """Yield (t_s, NMEA bytes) per epoch of a receiver at local (x_m, y_m, z_m) about ``origin``.

    Arrays broadcast against ``t_s`` (seconds since ``start``); ``course_deg`` is from north,
    clockwise; ``quality`` is a FixQuality per epoch; ``sigma_m`` (horizontal 1-sigma) None
    writes no GST; ``diff_age_s`` / ``station_id`` (the corrections' age in s and station) go to
    every GGA's fields 13/14 (None: empty); ``with_sky`` adds GSA/GSV (the satellites, for gpsd's SKY).
    The truth given is what the receiver reports: add noise before. Heights are above the ellipsoid.
    """
    t = np.asarray(t_s, dtype=float)
    n = t.shape[0]

    def each(v: object) -> np.ndarray:
        return np.broadcast_to(np.asarray(v), (n,))

    lat, lon, alt = local_to_geodetic(each(x_m).astype(float), each(y_m).astype(float), each(z_m).astype(float),
                                      origin, projection)
    sp, co, q, sa, hd = each(speed_mps), each(course_deg), each(quality), each(sats), each(hdop)
    sig = None if sigma_m is None else each(sigma_m)
    for i in range(n):
        when = start + dt.timedelta(seconds=round(float(t[i]), 3))
        yield float(t[i]), nmea_write.epoch(when, float(lat[i]), float(lon[i]), float(alt[i]), FixQuality(int(q[i])),
                                            float(sp[i]), float(co[i]) % 360.0,
                                            None if sig is None else float(sig[i]), sats=int(sa[i]),
                                            hdop=float(hd[i]), diff_age_s=diff_age_s, station_id=station_id,
                                            with_sky=with_sky)


@dataclass(frozen=True)
class SimSettings:
    """Simulated drive: rates in Hz, speeds in m/s, lengths in metres, sigma in metres."""

    rate_hz: float = 10.0
    speed_mps: float = 4.0
    accel_mps2: float = 1.0
    stand_s: float = 1.0
    overrun_m: float = 20.0
    weave_m: float = 0.2
    sigma_fixed_m: float = 0.01
    sigma_float_m: float = 0.15
    float_s: float = 3.0
    seed: int = 0
    with_sky: bool = False  # also write GSA/GSV (satellites in view and used), as gpsd needs for SKY


@dataclass(frozen=True)
class RtkNoise:
    """RTK position noise: white noise of ``sigma`` (1-sigma, horizontal, metres) on a bias that
    drifts as ``bias = decay * bias + N(0, step)`` per epoch."""

    sigma_fixed_m: float = 0.01
    sigma_float_m: float = 0.15
    bias_step_fixed_m: float = 0.002
    bias_step_float_m: float = 0.02
    bias_decay: float = 0.99
    sigma_gps_m: float = 1.0  # a plain GPS fix (no corrections): metre-level
    bias_step_gps_m: float = 0.05


class RtkError:
    """The receiver's position error, one epoch at a time: ``bias = decay * bias + N(0, step)``, plus
    white noise of ``sigma / sqrt(2)`` per axis (east, north, metres). The one GNSS error model: the
    NMEA receiver below and the driving simulator's GNSS sensor (:mod:`av4ev_cli.sim.sensors`) use it."""

    def __init__(self, noise: RtkNoise, rng: np.random.Generator) -> None:
        self.noise, self.rng = noise, rng
        self.bias = np.zeros(2)  # of the RTK solution
        self.bias_gps = np.zeros(2)  # of the plain GPS solution (its own: an RTK fix does not inherit it)

    def step(self, is_float: bool = False, gps: bool = False) -> tuple[np.ndarray, float]:
        """(east, north) error (m) of the next epoch and its horizontal 1-sigma (m); ``gps``: a plain GPS
        fix (no corrections), else RTK float (``is_float``) or fixed."""
        n = self.noise
        if gps:
            self.bias_gps = self.bias_gps * n.bias_decay + self.rng.normal(0.0, n.bias_step_gps_m, 2)
            return self.bias_gps + self.rng.normal(0.0, n.sigma_gps_m / math.sqrt(2.0), 2), n.sigma_gps_m
        sigma = n.sigma_float_m if is_float else n.sigma_fixed_m
        self.bias = self.bias * n.bias_decay + self.rng.normal(0.0, n.bias_step_float_m if is_float else
                                                                n.bias_step_fixed_m, 2)
        return self.bias + self.rng.normal(0.0, sigma / math.sqrt(2.0), 2), sigma


class GnssSensor:
    """The simulated RTK receiver: true positions in the local frame in, NMEA bytes out.

    Its noise state (the drifting bias) is kept between calls, so a simulation loop can feed it
    one epoch at a time; ``is_float`` marks RTK float epochs (more noise, quality rtk-float).
    """

    def __init__(self, origin: Origin, projection: Projection = "enu", noise: RtkNoise = RtkNoise(),
                 seed: int = 0, start: dt.datetime = SIM_START) -> None:
        self.origin, self.projection, self.noise, self.start = origin, projection, noise, start
        self.error = RtkError(noise, np.random.default_rng(seed))

    def epochs(self, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, *, speed_mps: np.ndarray | float,
               course_deg: np.ndarray | float, is_float: np.ndarray | bool = False, gps: np.ndarray | bool = False,
               z_m: float = 1.0, diff_age_s: float | None = None,
               station_id: int | None = None, with_sky: bool = False) -> Iterator[tuple[float, bytes]]:
        """(t_s, NMEA bytes) per epoch of the receiver at the true (x_m, y_m) at ``t_s`` seconds since start.

        Per epoch the solution is RTK fixed, RTK float (``is_float``) or a plain GPS fix (``gps``, which
        wins); ``diff_age_s`` / ``station_id`` fill GGA fields 13/14 (the corrections' age, s, and station);
        ``with_sky`` adds GSA/GSV sentences.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        flt = np.broadcast_to(np.asarray(is_float, dtype=bool), t.shape)
        plain = np.broadcast_to(np.asarray(gps, dtype=bool), t.shape)
        sigma = np.empty(len(t))
        off = np.empty((len(t), 2))
        for i in range(len(t)):  # sequential: the bias is a random walk with decay (AR(1))
            off[i], sigma[i] = self.error.step(bool(flt[i]), gps=bool(plain[i]))
        quality = np.where(plain, int(FixQuality.GPS), np.where(flt, int(FixQuality.RTK_FLOAT),
                                                                 int(FixQuality.RTK_FIXED)))
        yield from nmea_stream(t, np.asarray(x_m, dtype=float) + off[:, 0], np.asarray(y_m, dtype=float) + off[:, 1],
                               self.origin, projection=self.projection, z_m=z_m, speed_mps=speed_mps,
                               course_deg=course_deg, quality=quality, sigma_m=sigma,
                               sats=np.where(plain, 8, np.where(flt, 11, 18)),
                               hdop=np.where(plain, 1.6, np.where(flt, 1.1, 0.6)), start=self.start,
                               diff_age_s=diff_age_s, station_id=station_id, with_sky=with_sky)


def simulate(track: Track, settings: SimSettings = SimSettings(),
             start: dt.datetime = SIM_START) -> Iterator[tuple[float, bytes]]:
    """Yield (seconds since start, NMEA bytes of one epoch) for one lap plus the overrun, through
    :class:`GnssSensor`."""
    origin = track.require_origin("the simulated receiver")
    pts = loop(track.xy_m, track.closed)
    seg = track.segment_lengths_m
    s_pts = np.concatenate([[0.0], np.cumsum(seg)])
    lap = float(s_pts[-1])
    if lap <= 0:  # checked before the first epoch: an error after fixes were recorded would lose them
        raise InputError("track has zero length", str(track.path or track.name))
    total = lap + settings.overrun_m if track.closed else lap
    dt_s = 1.0 / settings.rate_hz
    # the drive along the centre line: arc length s and speed v per epoch
    ts, ss, vs = [], [], []
    t = s = v = 0.0
    while s <= total:
        if t >= settings.stand_s:
            v = min(settings.speed_mps, v + settings.accel_mps2 * dt_s)
        ts.append(t)
        ss.append(s)
        vs.append(v)
        s += v * dt_s
        t += dt_s
    t_arr, s_arr = np.asarray(ts), np.asarray(ss)
    u = s_arr % lap if track.closed else np.minimum(s_arr, lap)
    x = np.interp(u, s_pts, pts[:, 0])
    y = np.interp(u, s_pts, pts[:, 1])
    k = np.minimum(np.searchsorted(s_pts, u, side="right") - 1, len(seg) - 1)
    tangent = (pts[k + 1] - pts[k]) / np.maximum(seg[k], 1e-9)[:, None]
    weave = settings.weave_m * np.sin(2 * np.pi * s_arr / 37.0) * np.sin(2 * np.pi * s_arr / 113.0)
    x, y = x - tangent[:, 1] * weave, y + tangent[:, 0] * weave
    # one RTK float episode of float_s seconds from 40 % of the lap on
    reach = np.nonzero(s_arr >= 0.4 * lap)[0]
    is_float = np.zeros(len(t_arr), dtype=bool)
    if len(reach):
        t_float = t_arr[reach[0]]
        is_float = (t_arr >= t_float) & (t_arr < t_float + settings.float_s)
    course = np.degrees(np.arctan2(tangent[:, 0], tangent[:, 1])) % 360.0  # from north, clockwise
    sensor = GnssSensor(origin, cast(Projection, track.projection),
                        RtkNoise(settings.sigma_fixed_m, settings.sigma_float_m), settings.seed, start)
    yield from sensor.epochs(t_arr, x, y, speed_mps=np.asarray(vs), course_deg=course, is_float=is_float,
                             with_sky=settings.with_sky)


def loop_stream(lat0_deg: float = 40.4377, lon0_deg: float = -86.9444, radius_m: float = 20.0,
                speed_mps: float = 3.0, rate_hz: float = 5.0, laps: float = 1.2,
                quality: Callable[[int], FixQuality] | None = None,
                offset_m: Callable[[int], tuple[float, float]] | None = None,
                sigma_m: float | None = 0.01, start: dt.datetime = LOOP_START) -> bytes:
    """NMEA bytes of a receiver going round a circle about (lat0, lon0, 180 m), counter-clockwise,
    starting due east of the centre; noise-free. ``quality(i)`` and ``offset_m(i)`` (east, north
    metres added to epoch i) shape the stream, e.g. RTK float stretches or jumps."""
    n = int(laps * 2 * math.pi * radius_m / speed_mps * rate_hz)
    i = np.arange(n)
    a = speed_mps * i / rate_hz / radius_m
    x, y = radius_m * np.cos(a), radius_m * np.sin(a)
    if offset_m is not None:
        off = np.asarray([offset_m(int(k)) for k in i], dtype=float).reshape(n, 2)
        x, y = x + off[:, 0], y + off[:, 1]
    q = np.asarray([quality(int(k)) if quality is not None else FixQuality.RTK_FIXED for k in i], dtype=int)
    course = np.degrees(-a) % 360.0  # heading north at the start, turning left
    return b"".join(e for _, e in nmea_stream(i / rate_hz, x, y, Origin(lat0_deg, lon0_deg, 180.0),
                                              speed_mps=speed_mps, course_deg=course, quality=q, sigma_m=sigma_m,
                                              start=start))
