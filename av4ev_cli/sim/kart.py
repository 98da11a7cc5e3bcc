"""Kinematic bicycle kart driven through the MCS law and the actuator plant of :mod:`av4ev_cli.plant`.

The serial command (shaft angle in whole degrees, as the CAN frame carries it, and desired speed)
goes through :func:`plant.mcs_command` and :func:`plant.step`; the pose then moves along a
kinematic bicycle with the road-wheel angle = shaft angle / steering ratio, using the mean speed
and steer over the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from av4ev_cli import plant
from av4ev_cli.vehicle import Vehicle


@dataclass(frozen=True)
class KartState:
    """Rear-axle pose (m, m, rad CCW from east) and the plant's state."""

    x_m: float
    y_m: float
    yaw_rad: float
    plant: plant.PlantState = plant.PlantState()

    @property
    def speed_mps(self) -> float:
        return self.plant.speed_mps


@dataclass
class SimKart:
    """The simulated kart; :meth:`step` advances it under the held serial command."""

    vehicle: Vehicle
    state: KartState
    steer_cmd_deg: float = 0.0
    speed_cmd_mps: float = 0.0
    yaw_rate_radps: float = 0.0

    def __post_init__(self) -> None:
        self.params = plant.PlantParams.from_vehicle(self.vehicle)

    def command(self, steer_deg: float, speed_mps: float) -> None:
        """A serial command: the shaft angle is quantised to whole degrees."""
        self.steer_cmd_deg = float(round(steer_deg)) if math.isfinite(steer_deg) else self.steer_cmd_deg
        self.speed_cmd_mps = speed_mps if math.isfinite(speed_mps) else 0.0

    def step(self, dt_s: float) -> KartState:
        if dt_s <= 0:
            return self.state
        s = self.state
        cmd = plant.mcs_command(self.steer_cmd_deg, self.speed_cmd_mps, s.plant.speed_mps, self.params)
        p1 = plant.step(s.plant, cmd, dt_s, self.params)
        v = 0.5 * (s.plant.speed_mps + p1.speed_mps)
        wheel = math.radians(0.5 * (s.plant.steer_deg + p1.steer_deg)) / self.vehicle.steering_ratio
        w = v * math.tan(wheel) / self.vehicle.wheelbase_m
        yaw_mid = s.yaw_rad + 0.5 * w * dt_s
        self.yaw_rate_radps = w
        self.state = replace(s, x_m=s.x_m + v * math.cos(yaw_mid) * dt_s, y_m=s.y_m + v * math.sin(yaw_mid) * dt_s,
                             yaw_rad=s.yaw_rad + w * dt_s, plant=p1)
        return self.state
