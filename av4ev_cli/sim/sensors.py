"""The simulator's sensor models: noise and bias of the GNSS, IMU and wheel speed, as the samples of
:mod:`av4ev_cli.drive.samples` (positions local ENU metres of the GNSS antenna, yaw CCW from east).
"""

from __future__ import annotations

import math

import numpy as np

from av4ev_cli.drive.drive_config import SimConfig
from av4ev_cli.drive.samples import GnssFix, ImuSample
from av4ev_cli.gnss.receiver_model import RtkError, RtkNoise


class SensorModels:
    """Noise and bias of the simulated GNSS, IMU and wheel speed (one RNG per sensor, seeded)."""

    def __init__(self, cfg: SimConfig, seed: int) -> None:
        ss = np.random.SeedSequence(seed)
        g, i, w = (np.random.default_rng(s) for s in ss.spawn(3))
        self.cfg, self._g, self._i, self._w = cfg, g, i, w
        # the one GNSS error model (gnss/receiver_model.py), sized so each axis has cfg's sigma: a slowly wandering
        # offset of ~sigma/2 (decay 0.98 per epoch) under white noise of sigma*sqrt(0.75)
        s_fix, s_flt = cfg.gnss_sigma_m, cfg.gnss_float_sigma_m
        self.gnss_error = RtkError(RtkNoise(sigma_fixed_m=s_fix * math.sqrt(1.5), sigma_float_m=s_flt * math.sqrt(1.5),
                                            bias_step_fixed_m=0.1 * s_fix, bias_step_float_m=0.1 * s_flt,
                                            bias_decay=0.98), g)

    def gnss(self, t_s: float, x_m: float, y_m: float, is_float: bool = False) -> GnssFix:
        """A fix of the antenna at the true (x_m, y_m); ``sigma_m`` is the per-axis 1-sigma."""
        n, _ = self.gnss_error.step(is_float)
        sigma = self.cfg.gnss_float_sigma_m if is_float else self.cfg.gnss_sigma_m
        return GnssFix(t_s, x_m + float(n[0]), y_m + float(n[1]), max(sigma, 1e-3),
                       "rtk-float" if is_float else "rtk-fixed")

    def imu(self, t_s: float, yaw_rad: float, yaw_rate_radps: float, extra_bias_rad: float = 0.0) -> ImuSample:
        c = self.cfg
        return ImuSample(t_s, yaw_rad + extra_bias_rad + float(self._i.normal(0.0, c.imu_yaw_sigma_rad)),
                         yaw_rate_radps + c.imu_rate_bias_radps + float(self._i.normal(0.0, c.imu_rate_sigma_radps)))

    def wheel(self, speed_mps: float) -> float:
        return speed_mps + float(self._w.normal(0.0, self.cfg.wheel_sigma_mps)) if speed_mps != 0 else 0.0
