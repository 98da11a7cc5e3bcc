"""The loop on its own: stop commands on any exit, race-line sources, the start pose, determinism."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from _wrapped import WrappedSim

from av4ev_cli.drive.drive_config import DriveConfig
from av4ev_cli.drive.loop import DriveSetup, run
from av4ev_cli.drive.race_line import RaceLine, race_line_for
from av4ev_cli.errors import Terminated
from av4ev_cli.sim.faults import Faults
from av4ev_cli.sim.sim_backend import make_sim_backend, start_pose
from av4ev_cli.track import Track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
VEH = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")


def oval() -> Track:
    a = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    xy = np.column_stack([30 * np.cos(a), 15 * np.sin(a)])
    rl = np.column_stack([xy, np.full(len(a), 3.0)])
    return Track("oval", xy, np.full(len(a), 3.0), np.full(len(a), 3.0), True, raceline=rl)


class Exploding(WrappedSim):
    """Wraps the sim backend; raises ``exc`` on the n-th advance and records every command."""

    def __init__(self, inner, exc: BaseException | None, at: int) -> None:
        super().__init__(inner)
        self.exc, self.at, self.n = exc, at, 0
        self.sent: list[tuple[float, float]] = []

    def advance(self, t):
        self.n += 1
        if self.exc is not None and self.n == self.at:
            raise self.exc
        return self.inner.advance(t)

    def send(self, steer, speed):
        self.sent.append((steer, speed))
        self.inner.send(steer, speed)


def setup_for(track: Track, **kw) -> tuple[DriveSetup, object]:
    cfg = DriveConfig()
    line, src = race_line_for(track, VEH, None, 3.0)
    assert src == "track"
    be, per = make_sim_backend("pursuit", track, line, VEH, None, cfg, 0, Faults())
    return DriveSetup("pursuit", track, line, VEH, cfg, max_speed_mps=3.0, **kw), be


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), Terminated(), RuntimeError("boom")])
def test_any_exit_sends_the_stop_several_times(exc):
    setup, be = setup_for(oval(), duration_s=10.0)
    fb = Exploding(be, exc, at=150)
    with pytest.raises(type(exc)):
        run(setup, fb)
    tail = fb.sent[-5:]
    assert len(fb.sent) > 100 and all(v == 0.0 for _, v in tail)
    assert len({s for s, _ in tail}) == 1  # steering held
    assert any(v > 0 for _, v in fb.sent[:-5])


def test_laps_on_the_track_race_line_and_repeatable():
    setup, be = setup_for(oval(), laps=1)
    a = run(setup, be).summary
    assert a["laps_completed"] == 1 and a["off_track_events"] == 0 and a["stops"] == []
    prof = setup.raceline.lap_time_s(3.0)
    assert abs(a["lap_times_s"][0] / prof - 1) < 0.05
    setup2, be2 = setup_for(oval(), laps=1)
    b = run(setup2, be2).summary
    assert a["lap_times_s"] == b["lap_times_s"] and a["rms_cross_track_error_m"] == b["rms_cross_track_error_m"]


def test_should_stop_ends_the_run():
    setup, be = setup_for(oval(), duration_s=30.0)
    n = {"k": 0}

    def stop() -> bool:
        n["k"] += 1
        return n["k"] > 50

    s = run(setup, be, should_stop=stop).summary
    assert s["ended"] == "interrupted" and s["sim_time_s"] == pytest.approx(50 * 0.02, abs=0.03)


def test_start_pose_is_past_the_line_along_the_race_line():
    tr = oval()
    line = RaceLine.from_xyv(tr.raceline, True)
    p = start_pose(tr, line, 1.0)
    assert math.hypot(p.x_m - 30.0, p.y_m - 0.0) < 1.6
    assert abs(p.yaw_rad - math.pi / 2) < 0.25  # counter-clockwise oval: heading north at (30, 0)
