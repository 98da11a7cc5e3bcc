"""A simulated RTK receiver driving round a track, emitting real NMEA bytes.

The kart starts standing on the start/finish line for a second, accelerates to
``speed_mps`` and drives one lap plus ``overrun_m`` along the centre line with a
slow lateral weave (the driver), then stops sending. Positions carry RTK noise:
fixed solutions with ~1 cm white noise and a slowly drifting bias, and one RTK
float episode per lap with ~15 cm noise. The bytes go through the same NMEA
parser as a real receiver's.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.geo import local_to_geodetic
from av4ev_cli.gnss import nmea_write
from av4ev_cli.gnss.fix import FixQuality
from av4ev_cli.polyline import loop
from av4ev_cli.track import Track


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


SIM_START = dt.datetime(2024, 6, 1, 14, 0, 0, tzinfo=dt.UTC)


def simulate(track: Track, settings: SimSettings = SimSettings(),
             start: dt.datetime = SIM_START) -> Iterator[tuple[float, bytes]]:
    """Yield (seconds since start, NMEA bytes of one epoch) for one lap plus the overrun."""
    origin = track.require_origin("the simulated receiver")
    rng = np.random.default_rng(settings.seed)
    xy = track.xy_m
    pts = loop(xy, track.closed)
    seg = track.segment_lengths_m
    s_pts = np.concatenate([[0.0], np.cumsum(seg)])
    lap = float(s_pts[-1])
    if lap <= 0:  # checked before the first epoch: an error after fixes were recorded would lose them
        raise InputError("track has zero length", str(track.path or track.name))
    total = lap + settings.overrun_m if track.closed else lap
    dt_s = 1.0 / settings.rate_hz
    float_start = 0.4 * lap
    bias = np.zeros(2)
    t = s = v = 0.0
    float_until = -1.0
    while s <= total:
        if t >= settings.stand_s:
            v = min(settings.speed_mps, v + settings.accel_mps2 * dt_s)
        u = s % lap if track.closed else min(s, lap)
        x = float(np.interp(u, s_pts, pts[:, 0]))
        y = float(np.interp(u, s_pts, pts[:, 1]))
        k = min(int(np.searchsorted(s_pts, u, side="right")) - 1, len(seg) - 1)
        tx, ty = (pts[k + 1] - pts[k]) / max(seg[k], 1e-9)
        weave = settings.weave_m * math.sin(2 * math.pi * s / 37.0) * math.sin(2 * math.pi * s / 113.0)
        x, y = x - ty * weave, y + tx * weave
        if float_until < 0 and s >= float_start:
            float_until = t + settings.float_s
        is_float = float_until > 0 and t < float_until
        quality = FixQuality.RTK_FLOAT if is_float else FixQuality.RTK_FIXED
        sigma = settings.sigma_float_m if is_float else settings.sigma_fixed_m
        bias = bias * 0.99 + rng.normal(0.0, 0.002 if not is_float else 0.02, 2)
        nx, ny = bias + rng.normal(0.0, sigma / math.sqrt(2.0), 2)
        lat, lon, alt = local_to_geodetic(x + nx, y + ny, 1.0, origin, track.projection)
        course = math.degrees(math.atan2(tx, ty)) % 360.0  # from north, clockwise
        when = start + dt.timedelta(seconds=round(t, 3))
        yield t, nmea_write.epoch(when, float(lat), float(lon), float(alt), quality, v, course, sigma,
                                  sats=18 if not is_float else 11, hdop=0.6 if not is_float else 1.1)
        s += v * dt_s
        t += dt_s
