"""The kart's pose sensors for ``--backend kart --mode pursuit``: GNSS, dual-antenna heading, BNO055.

The devices are read through the device layer: the receiver through
:class:`~av4ev_cli.links.gnss_link.GnssLink` (serial NMEA or gpsd), the BNO055 through
:class:`~av4ev_cli.links.imu_link.ImuLink`; this module only listens to them.

* GNSS: each fix with a position becomes a :class:`GnssFix` of the main antenna in the track's
  local ENU frame, stamped (loop clock, s) when it arrived.
* Dual-antenna heading: the link's headings (HDT, Septentrio ``$PSSN,HRP`` on the serial port;
  gpsd's ATT); yaw = 90 deg - heading - ``heading_offset_deg``.
* BNO055 (``imu_port``): yaw rate and relative yaw are trusted; its heading zero is arbitrary (IMU
  mode) or magnetic, so it is aligned (:class:`ImuAlignment`): from the first dual-antenna heading,
  or else from the GNSS course while driving straight (``course_min_speed_mps`` and ``|yaw rate| <
  course_max_rate_radps`` over ``course_fixes`` fixes in a row). Before that no heading goes out.
  After it, every dual-antenna heading keeps pulling the zero towards itself (``dual_antenna_gain``
  per heading: a time constant of 5 s at 10 Hz), so the gyro's drift does not build up over a run;
  a heading more than ``dual_antenna_reject_deg`` off (multipath, a lost baseline) is not used.
* Without a BNO055 the dual-antenna heading is the heading (its yaw rate from successive headings).

A serial fix is stamped with the arrival of the epoch's last byte (the parser hands the epoch on
once the line has been quiet for 10 ms); a gpsd fix when its report arrives. Fixes are handed on
only once a heading is known, so the EKF's first fix applies the lever arm
with the right yaw. Everything is handed to the loop through :meth:`take` in time order.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from av4ev_cli.drive.samples import GnssFix, ImuSample, Sample
from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin, geodetic_to_local, wrap_pi
from av4ev_cli.gnss.fix import Fix, FixQuality
from av4ev_cli.gnss.heading import Heading, yaw_from_heading
from av4ev_cli.links.bno055_protocol import Motion
from av4ev_cli.links.gnss_link import GnssItem, GnssLink
from av4ev_cli.links.imu_link import ImuLink

QUALITY = {FixQuality.RTK_FIXED: "rtk-fixed", FixQuality.RTK_FLOAT: "rtk-float"}


wrap = wrap_pi  # (-pi, pi], radians


@dataclass(frozen=True)
class PoseConfig:
    """Where the pose sensors are and how the IMU is aligned."""

    origin: Origin
    projection: str = "enu"
    heading_offset_deg: float = 0.0
    gnss_port: str | None = None
    gnss_baud: int = 115200
    gpsd: str | None = None  # HOST:PORT
    imu_port: str | None = None
    imu_rate_hz: float = 50.0
    course_min_speed_mps: float = 1.5
    course_max_rate_radps: float = 0.05
    course_fixes: int = 5
    dual_antenna_gain: float = 0.02
    dual_antenna_reject_deg: float = 20.0
    dual_antenna_realign_after: int = 30  # rejected headings in a row that agree: align again (3 s at 10 Hz)
    corrections: Any = None  # a started gnss.corrections.Corrections (--ntrip): RTCM in, fixes out for its GGA


class ImuAlignment:
    """The BNO055's heading zero: true yaw = relative yaw + ``offset_rad`` (radians, CCW from east).

    ``None`` until the first alignment; then each dual-antenna heading corrects it by ``gain`` of
    the difference (a first-order filter on the gyro's drift), unless the difference exceeds
    ``reject_rad``. ``realign_after`` rejected headings in a row that agree with one another (within
    a quarter of ``reject_rad``) mean the zero itself is wrong (a bad first heading, a course
    alignment that was off, a BNO055 that reset): it is aligned again on them.
    """

    def __init__(self, gain: float = 0.02, reject_rad: float = math.radians(20.0), realign_after: int = 30) -> None:
        self.gain, self.reject_rad, self.realign_after = gain, reject_rad, realign_after
        self.offset_rad: float | None = None
        self.by: str | None = None
        self.corrections = 0  # dual-antenna headings used after the first alignment
        self.rejected = 0
        self.realigned = 0
        self._run: list[float] = []  # the offsets the headings rejected in a row would give

    def align(self, yaw_rad: float, relative_yaw_rad: float, by: str) -> None:
        """Set the zero so that ``relative_yaw_rad`` reads ``yaw_rad`` now."""
        self.offset_rad = wrap(yaw_rad - relative_yaw_rad)
        self.by = by

    def dual_antenna(self, yaw_rad: float, relative_yaw_rad: float) -> None:
        """A true heading at the same time as ``relative_yaw_rad``: the first aligns, later ones correct."""
        if self.offset_rad is None:
            self.align(yaw_rad, relative_yaw_rad, "dual-antenna")
            return
        err = wrap(yaw_rad - (relative_yaw_rad + self.offset_rad))
        if abs(err) > self.reject_rad:
            self.rejected += 1
            self._run.append(wrap(yaw_rad - relative_yaw_rad))
            if len(self._run) >= self.realign_after:
                ref = self._run[-1]
                if max(abs(wrap(o - ref)) for o in self._run) <= self.reject_rad / 4:
                    self.align(yaw_rad, relative_yaw_rad, "dual-antenna (again)")
                    self.realigned += 1
                self._run.clear()
            return
        self._run.clear()
        self.offset_rad = wrap(self.offset_rad + self.gain * err)
        self.corrections += 1

    def yaw(self, relative_yaw_rad: float) -> float | None:
        return None if self.offset_rad is None else wrap(relative_yaw_rad + self.offset_rad)


class PoseSensors:
    """GNSS + heading for the loop; ``start()``, ``take()`` each tick, ``close()``."""

    def __init__(self, cfg: PoseConfig, clock: Callable[[], float]) -> None:
        self.cfg, self.clock = cfg, clock
        self._lock = threading.Lock()
        self._out: deque[Sample] = deque(maxlen=5000)
        self.alignment = ImuAlignment(cfg.dual_antenna_gain, math.radians(cfg.dual_antenna_reject_deg),
                                      cfg.dual_antenna_realign_after)
        self.fixes = 0
        self.headings = 0
        self._imu_rel: float | None = None
        self._imu_rate = 0.0
        self._straight = 0
        self._last_head: tuple[float, float] | None = None
        if cfg.gnss_port is None and cfg.gpsd is None:
            raise InputError("pursuit on the kart needs a GNSS source", "gnss_port")
        self.gnss = GnssLink(cfg.gnss_port, cfg.gnss_baud, None if cfg.gnss_port is not None else cfg.gpsd,
                             corrections=cfg.corrections, clock=clock)
        self.gnss.add_listener(self._on_gnss)
        self.imu: ImuLink | None = None
        if cfg.imu_port is not None:
            try:
                self.imu = ImuLink(cfg.imu_port, clock, rate_hz=cfg.imu_rate_hz)
                self.imu.require_mode()
            except BaseException:
                if self.imu is not None:
                    self.imu.close()
                self.gnss.close()
                raise
            self.imu.add_listener(self._on_imu)

    @property
    def heading_known(self) -> bool:
        return self.alignment.offset_rad is not None if self.imu is not None else self._last_head is not None

    @property
    def aligned_by(self) -> str | None:
        """How the BNO055 was aligned: "dual-antenna", "gnss-course", or None (not yet)."""
        return self.alignment.by

    def start(self) -> None:
        self.gnss.discard_input()  # NMEA queued while the operator was at the ARM prompt is old
        self.gnss.start()
        if self.imu is not None:
            self.imu.start()

    # --- the links' threads ------------------------------------------------------
    def _put(self, s: Sample) -> None:
        with self._lock:
            self._out.append(s)

    def _on_gnss(self, t: float, item: GnssItem) -> None:
        if isinstance(item, Fix):
            self._on_fix(t, item)
        elif isinstance(item, Heading):
            self._on_dual_antenna(t, yaw_from_heading(item.heading_deg, self.cfg.heading_offset_deg))

    def _on_dual_antenna(self, t: float, yaw: float) -> None:
        self.headings += 1
        if self.imu is not None:
            with self._lock:
                rel = self._imu_rel
                if rel is not None:
                    self.alignment.dual_antenna(yaw, rel)
            return
        rate = 0.0
        if self._last_head is not None and t > self._last_head[0]:
            rate = wrap(yaw - self._last_head[1]) / (t - self._last_head[0])
        self._last_head = (t, yaw)
        self._put(ImuSample(t, yaw, rate))

    def _on_imu(self, t: float, m: Motion) -> None:
        rel, rate = m.relative_yaw_rad, m.yaw_rate_radps
        with self._lock:
            self._imu_rel, self._imu_rate = rel, rate
            yaw = self.alignment.yaw(rel)
        if yaw is not None:
            self._put(ImuSample(t, yaw, rate))

    def _on_fix(self, t: float, f: Fix) -> None:
        if f.lat_deg is None or f.lon_deg is None or f.quality <= FixQuality.NONE:
            return
        x, y, _ = geodetic_to_local(f.lat_deg, f.lon_deg, 0.0, self.cfg.origin, self.cfg.projection)  # type: ignore[arg-type]
        self.fixes += 1
        if self.imu is not None and self.alignment.offset_rad is None:
            self._course_alignment(f)
        if not self.heading_known:
            return
        sigma = f.sigma_m if f.sigma_m is not None and f.sigma_m > 0 else 0.02
        self._put(GnssFix(t, float(x), float(y), sigma, QUALITY.get(f.quality, "gps")))

    def _course_alignment(self, f: Fix) -> None:
        """Driving straight and fast enough for ``course_fixes`` fixes: the course is the heading."""
        c = self.cfg
        with self._lock:
            rel, rate = self._imu_rel, self._imu_rate
        fast = f.speed_mps is not None and f.speed_mps >= c.course_min_speed_mps and f.course_deg is not None
        if rel is None or not fast or abs(rate) > c.course_max_rate_radps:
            self._straight = 0
            return
        self._straight += 1
        if self._straight >= c.course_fixes:
            assert f.course_deg is not None
            with self._lock:
                self.alignment.align(math.radians(90.0 - f.course_deg), rel, "gnss-course")

    # --- the loop's side -------------------------------------------------------
    def take(self) -> list[Sample]:
        with self._lock:
            out = list(self._out)
            self._out.clear()
        return out

    def close(self) -> None:
        if self.imu is not None:
            self.imu.close()
        self.gnss.close()
