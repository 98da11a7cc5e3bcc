"""Stage 2a of a tick, localise: the EKF (:mod:`av4ev_cli.drive.ekf`) fed with the tick's samples in their
time order, then predicted to the tick.

IMU: the yaw rate is an input, the yaw a heading update. MCS feedback: the wheel speed is an input. GNSS:
a position update of the antenna (the vehicle file's lever arm), its sigma by fix quality. The pose is the
rear-axle centre, local ENU metres, yaw counter-clockwise from east (rad). The kart is *localised* when the
filter has a position and a heading and a fix was accepted within ``safety.gnss_max_age_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from av4ev_cli.drive.drive_config import EkfConfig
from av4ev_cli.drive.ekf import Ekf
from av4ev_cli.drive.samples import GnssFix, ImuSample, McsFeedback, Sample


@dataclass(slots=True)
class PoseEstimate:
    """The EKF at the tick: pose (m, m, rad), speed (m/s, the wheel-speed input), and what it rests on.

    ``seen``: the (sensor, sample time) pairs the filter took this tick ("heading", "gnss": accepted by the
    gate; "mcs": a finite wheel speed), which the watchdog counts as fresh."""

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float
    initialised: bool  # it has a position (the log gets a pose)
    localised: bool  # a position, a heading and a recent fix: pursuit may drive, the geofence applies
    seen: list[tuple[str, float]] = field(default_factory=list)


def gnss_sigma_m(cfg: EkfConfig, fix: GnssFix) -> float:
    """The position sigma (m, per axis) the filter gives a fix of this quality."""
    return {"rtk-fixed": cfg.gnss_sigma_fixed_m, "rtk-float": cfg.gnss_sigma_float_m}.get(fix.quality,
                                                                                          cfg.gnss_sigma_other_m)


class Localiser:
    """The EKF and the time of the last accepted fix; call it once a tick with the tick's samples."""

    def __init__(self, cfg: EkfConfig, antenna_xy_m: tuple[float, float], gnss_max_age_s: float) -> None:
        self.cfg = cfg
        self.ekf = Ekf(cfg)
        self.antenna_xy_m = antenna_xy_m  # the GNSS antenna from the rear-axle centre, vehicle frame
        self.gnss_max_age_s = gnss_max_age_s
        self.last_fix_t_s = -math.inf

    def __call__(self, samples: list[Sample], t_s: float) -> PoseEstimate:
        ekf, seen = self.ekf, []
        for sample in samples:
            if isinstance(sample, ImuSample):
                ekf.predict_to(sample.t_s)
                ekf.set_inputs(omega_radps=sample.yaw_rate_radps)
                if ekf.update_heading(sample.t_s, sample.yaw_rad, self.cfg.heading_sigma_rad):
                    seen.append(("heading", sample.t_s))
            elif isinstance(sample, McsFeedback):
                if math.isfinite(sample.speed_mps):
                    ekf.predict_to(sample.t_s)
                    ekf.set_inputs(v_mps=sample.speed_mps)
                    seen.append(("mcs", sample.t_s))
            elif isinstance(sample, GnssFix) and self._fix(sample):
                seen.append(("gnss", sample.t_s))
        ekf.predict_to(t_s)
        x_m, y_m, yaw_rad = ekf.pose
        localised = ekf.initialised and ekf.heading_known and t_s - self.last_fix_t_s <= self.gnss_max_age_s
        return PoseEstimate(t_s, x_m, y_m, yaw_rad, ekf.v_mps, ekf.initialised, localised, seen)

    def _fix(self, fix: GnssFix) -> bool:
        """A position update on a finite fix; True when the gate took it."""
        if not (math.isfinite(fix.x_m) and math.isfinite(fix.y_m)):
            return False
        if not self.ekf.update_position(fix.t_s, fix.x_m, fix.y_m, gnss_sigma_m(self.cfg, fix), self.antenna_xy_m):
            return False
        self.last_fix_t_s = fix.t_s
        return True
