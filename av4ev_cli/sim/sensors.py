"""Sensor samples (what any backend hands the loop) and the simulator's sensor models.

Samples carry their own capture time ``t_s`` (s, loop clock). Positions are local ENU metres of
the GNSS antenna; yaw is CCW from east.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from av4ev_cli.drive.config import SimConfig


@dataclass(frozen=True)
class GnssFix:
    t_s: float
    x_m: float
    y_m: float
    sigma_m: float
    quality: str  # "rtk-fixed", "rtk-float", "gps"


@dataclass(frozen=True)
class ImuSample:
    t_s: float
    yaw_rad: float
    yaw_rate_radps: float


@dataclass(frozen=True)
class McsFeedback:
    t_s: float
    speed_mps: float
    steer_deg: float


@dataclass(frozen=True)
class CameraFrame:
    t_s: float
    image: np.ndarray  # BGR uint8


Sample = GnssFix | ImuSample | McsFeedback | CameraFrame


class SensorModels:
    """Noise and bias of the simulated GNSS, IMU and wheel speed (one RNG per sensor, seeded)."""

    def __init__(self, cfg: SimConfig, seed: int) -> None:
        ss = np.random.SeedSequence(seed)
        g, i, w = (np.random.default_rng(s) for s in ss.spawn(3))
        self.cfg, self._g, self._i, self._w = cfg, g, i, w
        self._bias = np.zeros(2)

    def gnss(self, t_s: float, x_m: float, y_m: float, is_float: bool = False) -> GnssFix:
        sigma = self.cfg.gnss_float_sigma_m if is_float else self.cfg.gnss_sigma_m
        self._bias = 0.98 * self._bias + self._g.normal(0.0, 0.2 * sigma, 2)  # slowly wandering offset
        n = self._bias * 0.5 + self._g.normal(0.0, sigma, 2) * math.sqrt(0.75)
        return GnssFix(t_s, x_m + float(n[0]), y_m + float(n[1]), max(sigma, 1e-3),
                       "rtk-float" if is_float else "rtk-fixed")

    def imu(self, t_s: float, yaw_rad: float, yaw_rate_radps: float, extra_bias_rad: float = 0.0) -> ImuSample:
        c = self.cfg
        return ImuSample(t_s, yaw_rad + extra_bias_rad + float(self._i.normal(0.0, c.imu_yaw_sigma_rad)),
                         yaw_rate_radps + c.imu_rate_bias_radps + float(self._i.normal(0.0, c.imu_rate_sigma_radps)))

    def wheel(self, speed_mps: float) -> float:
        return speed_mps + float(self._w.normal(0.0, self.cfg.wheel_sigma_mps)) if speed_mps != 0 else 0.0
