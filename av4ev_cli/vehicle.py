"""The vehicle file: geometry, limits, actuator dynamics, sensor mounting.

Units are in the key names. Vehicle frame: x forward, y left, z up, origin at
the centre of the rear axle. Angles in degrees in the file, radians in code.
The schema is documented in ``docs/files.md``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from av4ev_cli.config import load_model
from av4ev_cli.schema import Finite, NonNeg, Positive, Strict


class GGVPoint(Strict):
    """One row of a g-g-v table: acceleration limits at a speed."""

    v_mps: NonNeg
    ax_max_mps2: Positive  # drive (acceleration) limit
    ax_min_mps2: Positive  # braking limit, as a positive number
    ay_max_mps2: Positive  # lateral limit


class Actuators(Strict):
    """First-order actuator models shared by the simulator and the emulator."""

    steer_rate_max_deg_s: Positive = 360.0  # steering-shaft slew rate limit
    steer_lag_s: NonNeg = 0.05  # steering-shaft first-order lag
    brake_build_up_s: NonNeg = 0.15  # brake-pressure build-up time constant
    speed_lag_s: NonNeg = 0.4  # drivetrain speed response time constant


class Gnss(Strict):
    """GNSS antenna lever arm from the rear-axle centre (vehicle frame) and heading offset."""

    antenna_x_m: Finite = 0.0
    antenna_y_m: Finite = 0.0
    antenna_z_m: Finite = 1.0
    heading_offset_deg: Finite = 0.0  # dual-antenna baseline yaw relative to vehicle x


class Camera(Strict):
    """Camera pose in the vehicle frame."""

    x_m: Finite = 0.0
    y_m: Finite = 0.0
    z_m: Finite = 1.2
    roll_deg: Finite = 0.0
    pitch_deg: Finite = 0.0  # positive tilts the view down
    yaw_deg: Finite = 0.0


class Vehicle(Strict):
    """Schema and model of a vehicle file."""

    name: Annotated[str, Field(min_length=1, strict=True)]
    source: Annotated[str, Field(strict=True)] = ""
    wheelbase_m: Positive
    track_width_m: Positive
    width_m: Positive  # overall width
    length_m: Positive
    rear_overhang_m: NonNeg = 0.35  # the footprint behind the rear axle (the AV4EV's, estimated, not measured)
    mass_kg: Positive
    max_steer_shaft_deg: Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0, lt=90)]
    steering_ratio: Positive = 2.0  # steering-shaft angle / road-wheel angle
    max_speed_mps: Positive
    max_accel_mps2: Positive
    max_decel_mps2: Positive
    max_lat_accel_mps2: Positive
    ggv: list[GGVPoint] | None = None
    actuators: Actuators = Actuators()
    gnss: Gnss = Gnss()
    camera: Camera = Camera()

    @model_validator(mode="after")
    def _check(self) -> Vehicle:
        if self.track_width_m > self.width_m:
            raise ValueError(f"track_width_m ({self.track_width_m}) must not exceed width_m ({self.width_m})")
        if self.rear_overhang_m > self.length_m:
            raise ValueError(f"rear_overhang_m ({self.rear_overhang_m}) must not exceed length_m ({self.length_m})")
        if self.max_steer_shaft_deg / self.steering_ratio >= 90:
            raise ValueError("max_steer_shaft_deg / steering_ratio must be below 90 degrees")
        if self.ggv is not None:
            v = [p.v_mps for p in self.ggv]
            if len(v) < 2 or any(b <= a for a, b in zip(v, v[1:], strict=False)):
                raise ValueError("ggv: needs at least 2 rows with strictly increasing v_mps")
        return self

    @property
    def max_wheel_angle_rad(self) -> float:
        """Largest road-wheel angle, from the shaft clamp and the steering ratio."""
        return math.radians(self.max_steer_shaft_deg / self.steering_ratio)

    @property
    def min_turn_radius_m(self) -> float:
        """Kinematic-bicycle turning radius at the rear axle at full lock."""
        return self.wheelbase_m / math.tan(self.max_wheel_angle_rad)

    def accel_limits(self, v_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ax_max, ax_brake, ay_max) in m/s^2 at each speed, from the g-g-v table or constants."""
        v = np.asarray(v_mps, dtype=float)
        if self.ggv is None:
            ones = np.ones_like(v)
            return ones * self.max_accel_mps2, ones * self.max_decel_mps2, ones * self.max_lat_accel_mps2
        t = np.array([[p.v_mps, p.ax_max_mps2, p.ax_min_mps2, p.ay_max_mps2] for p in self.ggv])
        return (np.interp(v, t[:, 0], t[:, 1]), np.interp(v, t[:, 0], t[:, 2]), np.interp(v, t[:, 0], t[:, 3]))


def load_vehicle(path: Path) -> Vehicle:
    """Load and validate a vehicle YAML file. InputError (one line) on any problem."""
    return load_model(Vehicle, Path(path))
