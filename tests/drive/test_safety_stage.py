"""The safety stage: what goes out (a stop holds the steering, the cap comes last), the stop and resume
events, the first stop disarming, the geofence only on a localised pose, the stops on exit."""

from __future__ import annotations

import math

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.control import Proposal
from av4ev_cli.drive.drive_config import SafetyConfig
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.safety import Safety
from av4ev_cli.drive.samples import GroundTruth, Sample
from av4ev_cli.drive.track_position import Placement
from av4ev_cli.drive.watchdog import Command

CFG = SafetyConfig()
INSIDE = Placement(-1.0, -1.0, 0.0)


class Recorder(Backend):
    """A backend that keeps what it was sent; ``disarm`` clears ``armed`` when ``disarms``."""

    name = "test"
    has_ground_truth = False
    needs: tuple[str, ...] = ()
    end_s = None

    def __init__(self, disarms: bool = False) -> None:
        self.armed, self.disarms = True, disarms
        self.sent: list[tuple[float, float]] = []
        self.stops: list[float] = []
        self.disarmed = 0

    def advance(self, t_s: float) -> list[Sample]:
        return []

    def send(self, steer_deg: float, speed_mps: float) -> None:
        self.sent.append((steer_deg, speed_mps))

    def stop(self, steer_deg: float) -> None:
        self.stops.append(steer_deg)

    def disarm(self) -> None:
        self.disarmed += 1
        if self.disarms:
            self.armed = False

    def truth(self) -> GroundTruth | None:
        return None

    def close(self) -> None:
        pass


def pose(t_s: float, localised: bool = True) -> PoseEstimate:
    return PoseEstimate(t_s, 0.0, 0.0, 0.0, 1.0, True, localised)


def fresh(t_s: float) -> list[tuple[str, float]]:
    return [("gnss", t_s), ("mcs", t_s)]


def drive(safety: Safety, backend: Recorder, t0_s: float, t1_s: float, seen: bool, command: Command,
          placement: Placement = INSIDE) -> list:
    out, k = [], round(t0_s / 0.02)
    while k * 0.02 < t1_s - 1e-9:
        t_s = k * 0.02
        out.append(safety(t_s, Proposal(command), pose(t_s), placement, fresh(t_s) if seen else [], backend))
        k += 1
    return out


def test_stale_data_stops_with_the_steering_held_and_resumes_after_the_hold():
    safety, be = Safety(CFG, ("gnss", "mcs"), 5.0), Recorder()
    go = Command(10.0, 3.0)
    before = drive(safety, be, 0.0, 1.0, True, go)
    assert all(not v.stopped and v.event is None for v in before) and be.sent[-1] == (10.0, 3.0)
    silent = drive(safety, be, 1.0, 2.0, False, Command(-20.0, 3.0))
    stop = next(v for v in silent if v.stopped)
    assert stop.event == "stop" and stop.causes == ["gnss-stale", "mcs-stale"] and stop.command == Command(-20.0, 0.0)
    assert [s["reason"] for s in safety.stops] == ["gnss-stale,mcs-stale"] and be.disarmed == 1
    assert 1.48 <= safety.stops[0]["t_s"] <= 1.5  # the last fresh data at 0.98 s, stale 0.5 s later
    back = drive(safety, be, 2.0, 4.0, True, go)
    resume = next(v for v in back if not v.stopped)
    assert resume.event == "resume" and resume.command == go
    assert [v.event for v in back].count("resume") == 1 and back.index(resume) == round(CFG.resume_after_s / 0.02)
    held = be.sent[len(before) + silent.index(stop):len(before) + len(silent) + back.index(resume)]
    assert len(held) > 50 and set(held) == {(-20.0, 0.0)}  # the steering last sent, held through the stop


def test_the_cap_comes_last_and_nan_is_a_stop():
    safety, be = Safety(CFG, (), 2.0), Recorder()
    assert safety(0.0, Proposal(Command(5.0, 4.0)), pose(0.0), INSIDE, [], be).command == Command(5.0, 2.0)
    assert safety(0.02, Proposal(Command(5.0, math.nan)), pose(0.02), INSIDE, [], be).command == Command(5.0, 0.0)


def test_the_geofence_latches_only_on_a_localised_pose():
    out = Placement(-1.0, CFG.geofence_margin_m + 0.1, 0.0)
    safety, be = Safety(CFG, (), 5.0), Recorder()
    v = safety(0.0, Proposal(Command(0.0, 2.0)), pose(0.0, localised=False), out, [], be)
    assert not v.stopped and not safety.geofence_latched
    v = safety(0.02, Proposal(Command(0.0, 2.0)), pose(0.02), out, [], be)
    assert v.stopped and v.causes == ["geofence"] and safety.geofence_latched
    v = safety(5.0, Proposal(Command(0.0, 2.0)), pose(5.0), INSIDE, [], be)
    assert v.stopped and v.causes == ["geofence"]  # for good


def test_no_gap_and_a_disarmed_kart_are_causes():
    safety, be = Safety(CFG, (), 5.0), Recorder(disarms=True)
    v = safety(0.0, Proposal(Command(3.0, 0.0), None, no_gap=True), pose(0.0), INSIDE, [], be)
    assert v.stopped and v.causes == ["no-gap", "disarmed"] and v.event == "stop" and be.disarmed == 1
    assert safety.stops == [{"reason": "no-gap,disarmed", "t_s": 0.0}]
    v = safety(0.02, Proposal(Command(3.0, 2.0)), pose(0.02), INSIDE, [], be)
    assert v.stopped and v.causes == ["disarmed"] and be.disarmed == 1  # disarmed once, at the stop


def test_stops_on_exit_hold_the_last_steering():
    safety, be = Safety(CFG, (), 5.0), Recorder()
    safety(0.0, Proposal(Command(-8.0, 2.0)), pose(0.0), INSIDE, [], be)
    safety.stop_on_exit(be)
    assert be.stops == [-8.0] * CFG.stop_repeats
    safety.operator_stop(1.23456)
    assert safety.stops == [{"reason": "operator", "t_s": 1.235}]


def test_deadlines_and_ages():
    safety, be = Safety(CFG, ("mcs",), 5.0), Recorder()
    for _ in range(CFG.missed_deadlines):
        safety.deadline(True)
    v = safety(0.0, Proposal(Command(0.0, 1.0)), pose(0.0), INSIDE, [("mcs", 0.0)], be)
    assert v.causes == ["deadlines"]
    assert safety.ages_s(0.25) == {"mcs": 0.25}
