"""The loop's own stops (no gap for follow-the-gap, the kart disarmed) get the watchdog's resume hold:
after the cause clears, the kart stays stopped ``safety.resume_after_s`` before it may move."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _wrapped import WrappedSim

from av4ev_cli.drive.drive_config import DriveConfig
from av4ev_cli.drive.loop import DriveSetup, run
from av4ev_cli.drive.race_line import race_line_for
from av4ev_cli.drive.watchdog import Watchdog
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.sim.faults import Faults, parse_fault
from av4ev_cli.sim.sim_backend import make_sim_backend
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
TRACK = load_track(REPO / "tracks" / "purdue-gp.yaml")
VEH = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
CAL = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
HOLD_S = DriveConfig().safety.resume_after_s


class Recorder(WrappedSim):
    """Wraps the sim backend: the loop's time at each tick and every command sent, with that time."""

    def __init__(self, inner) -> None:
        super().__init__(inner)
        self.now = 0.0
        self.sent: list[tuple[float, float]] = []  # (loop time, speed)

    def advance(self, t):
        self.now = t
        return self.inner.advance(t)

    def send(self, steer, speed):
        self.sent.append((self.now, speed))
        self.inner.send(steer, speed)


class Blinded:
    """The real perception, but for frames reaching the loop in [t0, t1) every ray is blocked at 0 m
    (grass right in front of the kart): follow-the-gap finds no gap. ``clear_s`` is the loop time
    of the first frame seen normally again."""

    def __init__(self, inner, be: Recorder, t0: float, t1: float) -> None:
        self.inner, self.be, self.t0, self.t1 = inner, be, t0, t1
        self.cal = inner.cal
        self.blinded: list[float] = []
        self.clear_s: float | None = None

    def __call__(self, image):
        scan = self.inner(image)
        now = self.be.now
        if self.t0 <= now < self.t1:
            self.blinded.append(now)
            scan.ranges_m = np.zeros_like(scan.ranges_m)
        elif now >= self.t1 and self.clear_s is None:
            self.clear_s = now
        return scan


def test_watchdog_holds_the_loops_own_causes():
    dog = Watchdog(needs=())
    assert dog.update(0.0, also=("no-gap",)) == (True, ["no-gap"])
    assert dog.update(0.5) == (True, [])  # cleared, held
    assert dog.update(0.5 + HOLD_S - 0.01) == (True, [])
    assert dog.update(0.5 + HOLD_S) == (False, [])
    assert dog.update(2.0, also=("no-gap", "disarmed", "no-gap")) == (True, ["no-gap", "disarmed"])


def test_a_brief_no_gap_holds_the_stop_for_the_resume_time():
    cfg = DriveConfig()
    line, _ = race_line_for(TRACK, VEH, None, 4.0)
    inner, per = make_sim_backend("reactive", TRACK, line, VEH, CAL, cfg, 0, Faults())
    be = Recorder(inner)
    blind = Blinded(per, be, 3.0, 3.1)
    setup = DriveSetup("reactive", TRACK, line, VEH, cfg, duration_s=6.0, max_speed_mps=4.0, perception=blind)
    s = run(setup, be).summary
    assert 2 <= len(blind.blinded) <= 4 and blind.clear_s is not None  # about 0.1 s of frames without a gap
    assert len(s["stops"]) == 1 and s["stops"][0]["reason"] == "no-gap"
    stop_t = s["stops"][0]["t_s"]
    assert stop_t == pytest.approx(blind.blinded[0], abs=5e-4)  # (rounded to ms)
    ticks = be.sent[: -cfg.safety.stop_repeats]  # the loop's commands, without the exit's stops
    assert any(v > 0 for t, v in ticks if t < stop_t)  # it was driving
    held = [v for t, v in ticks if stop_t <= t < blind.clear_s + HOLD_S - 1e-6]
    assert len(held) > 30 and all(v == 0.0 for v in held)  # stopped for the hold after the gap came back
    resumed = next(t for t, v in ticks if t >= stop_t and v > 0)
    assert blind.clear_s + HOLD_S - 1e-6 <= resumed <= blind.clear_s + HOLD_S + 1.5 / cfg.camera.rate_hz
    assert inner.truth().speed_mps > 0.5  # and drove on


class Disarming(Recorder):
    """The kart's arming, on the simulator: a safety stop disarms; the operator arms again at ``arm_at_s``."""

    def __init__(self, inner, arm_at_s: float) -> None:
        super().__init__(inner)
        self.arm_at_s = arm_at_s
        self.disarmed_at: list[float] = []

    def disarm(self) -> None:
        self.armed = False
        self.disarmed_at.append(self.now)

    def advance(self, t):
        if not self.armed and t >= self.arm_at_s:
            self.armed = True  # the operator presses A
        return super().advance(t)


def test_after_arming_again_the_kart_waits_the_resume_time():
    cfg = DriveConfig()
    line, _ = race_line_for(TRACK, VEH, None, 4.0)
    inner, _ = make_sim_backend("pursuit", TRACK, line, VEH, None, cfg, 0, Faults((parse_fault("gnss-dropout@3:1"),)))
    be = Disarming(inner, arm_at_s=6.0)
    setup = DriveSetup("pursuit", TRACK, line, VEH, cfg, duration_s=9.0, max_speed_mps=4.0)
    s = run(setup, be).summary
    assert len(s["stops"]) == 1 and s["stops"][0]["reason"] == "gnss-stale,disarmed"
    assert be.disarmed_at == [s["stops"][0]["t_s"]]
    ticks = be.sent[: -cfg.safety.stop_repeats]
    # GNSS is back at 4 s, its hold is over at 5 s; the kart is armed at 6 s and waits until 7 s
    assert all(v == 0.0 for t, v in ticks if s["stops"][0]["t_s"] <= t < 6.0 + HOLD_S - 1e-6)
    resumed = next(t for t, v in ticks if t >= 6.0 and v > 0)
    assert resumed == pytest.approx(6.0 + HOLD_S, abs=0.021)
