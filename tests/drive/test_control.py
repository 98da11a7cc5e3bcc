"""The perceive and control stages: pursuit proposes only while localised; follow-the-gap on each new scan,
the last proposal between scans, and no gap a stop with the steering held."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from av4ev_cli.drive.control import GapControl, PursuitControl
from av4ev_cli.drive.drive_config import FtgConfig, PursuitConfig
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.perceive import Perceive, Perceived
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.samples import CameraFrame

SHAFT = math.radians(55.0)
ANGLES = np.linspace(-math.pi / 2, math.pi / 2, 361)
FRAME = CameraFrame(1.0, np.zeros((4, 4, 3), np.uint8))


def pose(localised: bool = True, x_m: float = 0.0, y_m: float = 0.0, yaw_rad: float = 0.0) -> PoseEstimate:
    return PoseEstimate(2.0, x_m, y_m, yaw_rad, 3.0, True, localised)


@dataclass
class Scan:
    angles_rad: np.ndarray
    ranges_m: np.ndarray


def scan(open_from: int, open_to: int) -> Perceived:
    ranges = np.zeros(361)
    ranges[open_from:open_to] = 10.0
    return Perceived(FRAME, Scan(ANGLES, ranges))


def line() -> RaceLine:
    x = np.arange(0.0, 100.0, 0.5)
    return RaceLine.from_xyv(np.column_stack([x, np.full(len(x), 1.0), np.full(len(x), 4.0)]), False)


def test_pursuit_holds_the_steering_at_speed_0_until_localised():
    control = PursuitControl(line(), PursuitConfig(), SHAFT, 5.0)
    p = control(pose(localised=False), None, -7.0)
    assert (p.command.steer_deg, p.command.speed_mps, p.target_xy_m, p.no_gap) == (-7.0, 0.0, None, False)
    p = control(pose(), None, -7.0)  # the line is 1 m to the left: steer left, at the line's speed
    assert p.command.steer_deg > 0 and p.command.speed_mps == pytest.approx(4.0)
    assert p.target_xy_m is not None and p.target_xy_m[1] == pytest.approx(1.0) and not p.no_gap


def test_the_gap_steers_to_the_middle_of_the_open_rays():
    control = GapControl(FtgConfig(), 2.0, SHAFT, 4.5)
    p = control(pose(), scan(200, 241), 0.0)  # rays 200..240 open: the middle is ray 220, 20 deg left
    assert p.command.steer_deg == pytest.approx(min(2.0 * 20.0, 55.0)) and not p.no_gap
    assert p.command.speed_mps <= 4.5  # the run's cap
    assert control(pose(), None, 0.0) is p  # no new scan: the last proposal stands


def test_no_gap_stops_with_the_steering_held():
    control = GapControl(FtgConfig(), 2.0, SHAFT, 5.0)
    p = control(pose(), scan(0, 0), 12.0)
    assert (p.command.steer_deg, p.command.speed_mps, p.no_gap) == (12.0, 0.0, True)
    assert control(pose(), None, 3.0).no_gap  # held until a scan with a gap


def test_perceive_runs_the_pipeline_once_per_new_frame():
    seen = []

    class Pipeline:
        cal = type("Cal", (), {"reference_offset_m": (1.5, 0.0)})()

        def __call__(self, image):
            seen.append(image.shape)
            return Scan(ANGLES, np.zeros(361))

    perceive = Perceive(Pipeline())
    assert perceive(None) is None and seen == []
    got = perceive(FRAME)
    assert got is not None and got.frame is FRAME and seen == [(4, 4, 3)]
    assert perceive.reference_offset_m == (1.5, 0.0)
    assert Perceive(None)(FRAME) is None  # pursuit: nothing to perceive
