"""Stage 3 of a tick, control: the mode's controller proposes a command (before safety has its say).

pursuit: adaptive pure pursuit (:mod:`av4ev_cli.drive.pursuit`) on the EKF pose, every tick while localised;
not localised, it proposes speed 0 with the steering held. reactive: follow-the-gap
(:mod:`av4ev_cli.drive.ftg`) on each new scan; between scans the last proposal stands; no gap is speed 0
with the steering held, and a cause to stop. Steering: the shaft angle (deg, left +); speed m/s, capped at
the run's ``max_speed_mps``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from av4ev_cli.drive.drive_config import FtgConfig, PursuitConfig
from av4ev_cli.drive.ftg import follow_the_gap
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.perceive import Perceived
from av4ev_cli.drive.pursuit import Pursuit
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.watchdog import Command


@dataclass(slots=True)
class Proposal:
    """The controller's command; ``target_xy_m`` pursuit's lookahead point (local ENU), ``no_gap`` True when
    follow-the-gap found no gap in the last scan."""

    command: Command
    target_xy_m: tuple[float, float] | None = None
    no_gap: bool = False


class Controller(Protocol):
    def __call__(self, pose: PoseEstimate, perceived: Perceived | None, held_steer_deg: float) -> Proposal:
        """This tick's proposal; ``held_steer_deg``: the steering last sent (a stop holds it)."""
        ...


class PursuitControl:
    """Pure pursuit of ``line`` (the shaft clipped to ``max_shaft_rad``, the line's speeds to ``speed_cap_mps``)."""

    def __init__(self, line: RaceLine, cfg: PursuitConfig, max_shaft_rad: float, speed_cap_mps: float) -> None:
        self.pursuit = Pursuit(line, cfg, max_shaft_rad, speed_cap_mps)

    def __call__(self, pose: PoseEstimate, perceived: Perceived | None, held_steer_deg: float) -> Proposal:
        if not pose.localised:
            return Proposal(Command(held_steer_deg, 0.0))
        out = self.pursuit(pose.x_m, pose.y_m, pose.yaw_rad, pose.speed_mps, pose.t_s)
        return Proposal(Command(math.degrees(out.shaft_rad), out.speed_mps), out.target_xy)


class GapControl:
    """Follow-the-gap (road-wheel angle times ``steering_ratio``, clipped to ``max_shaft_rad``)."""

    def __init__(self, cfg: FtgConfig, steering_ratio: float, max_shaft_rad: float, speed_cap_mps: float) -> None:
        self.cfg, self.steering_ratio, self.max_shaft_rad = cfg, steering_ratio, max_shaft_rad
        self.speed_cap_mps = speed_cap_mps
        self.last = Proposal(Command(0.0, 0.0))

    def __call__(self, pose: PoseEstimate, perceived: Perceived | None, held_steer_deg: float) -> Proposal:
        if perceived is None:
            return self.last
        scan = perceived.scan
        gap = follow_the_gap(scan.ranges_m, scan.angles_rad, self.cfg, self.steering_ratio, self.max_shaft_rad)
        if gap.found:
            command = Command(math.degrees(gap.shaft_rad), min(gap.speed_mps, self.speed_cap_mps))
        else:
            command = Command(held_steer_deg, 0.0)
        self.last = Proposal(command, None, not gap.found)
        return self.last
