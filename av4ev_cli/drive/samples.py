"""What every backend hands the driving loop: timestamped sensor samples, and the simulator's ground truth.

Samples carry their own capture time ``t_s`` (s, the loop's clock). Positions are local ENU metres
(x east, y north) of the GNSS antenna; yaw is counter-clockwise from east (rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class GnssFix:
    """A position fix of the main antenna; ``sigma_m`` the per-axis 1-sigma (m)."""

    t_s: float
    x_m: float
    y_m: float
    sigma_m: float
    quality: str  # "rtk-fixed", "rtk-float", "gps"


@dataclass(frozen=True)
class ImuSample:
    """Heading (rad, CCW from east) and yaw rate (rad/s, CCW positive)."""

    t_s: float
    yaw_rad: float
    yaw_rate_radps: float


@dataclass(frozen=True)
class McsFeedback:
    """The MCS's measured speed (m/s) and steering-shaft angle (deg, positive left)."""

    t_s: float
    speed_mps: float
    steer_deg: float


@dataclass(frozen=True)
class CameraFrame:
    """One camera image, stamped when it was captured (it may reach the loop later)."""

    t_s: float
    image: np.ndarray  # BGR uint8, height x width x 3


Sample = GnssFix | ImuSample | McsFeedback | CameraFrame


class GroundTruth(Protocol):
    """The true rear-axle pose and speed (simulator only): local ENU m, rad CCW from east, m/s."""

    @property
    def x_m(self) -> float: ...

    @property
    def y_m(self) -> float: ...

    @property
    def yaw_rad(self) -> float: ...

    @property
    def speed_mps(self) -> float: ...
