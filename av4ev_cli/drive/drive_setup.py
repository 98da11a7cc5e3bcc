"""What a run of the driving loop is given besides its backend: the mode, the track and race line, the
vehicle, the config and the run's limits (:class:`DriveSetup`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from av4ev_cli.drive.drive_config import DriveConfig
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle


@dataclass
class DriveSetup:
    """Everything a run needs besides the backend."""

    mode: str
    track: Track
    raceline: RaceLine
    vehicle: Vehicle
    cfg: DriveConfig
    laps: int = 3
    duration_s: float | None = None
    max_speed_mps: float = 5.0
    perception: Any = None  # av4ev_cli.perception.pipeline.Perception (reactive)
    realtime: bool = False
    log_raw: bool = False

    @property
    def rate_hz(self) -> float:
        """The tick rate: a tick per camera frame in reactive, the controller's rate in pursuit."""
        return self.cfg.camera.rate_hz if self.mode == "reactive" else self.cfg.pursuit.rate_hz
