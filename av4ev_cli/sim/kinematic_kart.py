"""Kinematic bicycle kart driven through the MCS law and the actuator plant of :mod:`av4ev_cli.plant`.

The serial command (shaft angle in whole degrees, as the CAN frame carries it, and desired speed)
goes through :func:`plant.mcs_command` and :func:`plant.step`; the pose then moves along the
plant's kinematic bicycle (:func:`plant.bicycle_step`: road-wheel angle = shaft angle / steering
ratio, the mean speed and steer over the step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        x, y, yaw, self.yaw_rate_radps = plant.bicycle_step(s.x_m, s.y_m, s.yaw_rad, s.plant, p1, dt_s,
                                                            self.vehicle.wheelbase_m, self.vehicle.steering_ratio)
        self.state = KartState(x, y, yaw, p1)  # (not dataclasses.replace: a hot path)
        return self.state
