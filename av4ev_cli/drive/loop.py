"""The driving loop: each tick runs the paper's pipeline as stages, one module each.

    ingest -> localise (EKF) -> where on the track -> perceive (reactive) -> control -> safety (sends)
           -> score -> emit (log, live view)

:func:`run` knows no backend in particular (:class:`av4ev_cli.drive.backend.Backend`): ``advance(t)``
gives the samples up to the tick, the safety stage sends the command, and the simulator's ``truth()``
is the pose the run is scored by. Pursuit ticks at ``pursuit.rate_hz`` (50 Hz), reactive at
``camera.rate_hz`` (30 Hz). Stops are speed 0 with the steering held; on any exit the stop goes out
``safety.stop_repeats`` times.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.control import Controller, GapControl, PursuitControl
from av4ev_cli.drive.drive_setup import DriveSetup
from av4ev_cli.drive.emit import Geo, LogEmit, NoLog, StatusEmit, Tick
from av4ev_cli.drive.geofence import TrackFrame
from av4ev_cli.drive.ingest import Ingest
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.localise import Localiser
from av4ev_cli.drive.perceive import Perceive
from av4ev_cli.drive.run_end import RunEnd
from av4ev_cli.drive.run_score import RunScore, Trace
from av4ev_cli.drive.run_summary import run_summary
from av4ev_cli.drive.safety import Safety, watched_sensors
from av4ev_cli.drive.tick_clock import TickClock
from av4ev_cli.drive.track_position import TrackPosition
from av4ev_cli.interrupts import raise_swallowed

if TYPE_CHECKING:
    from av4ev_cli.log.run_log import RunLog

MODES = ("pursuit", "reactive")
__all__ = ["MODES", "DriveSetup", "RunResult", "Stages", "Trace", "run"]


@dataclass
class RunResult:
    summary: dict[str, Any]
    trace: Trace
    laps: LapCounter
    least_margin_m: float = math.inf  # the footprint's least margin inside the nearer edge over the run (m)


@dataclass
class Stages:
    """The pipeline of one run, in tick order (each stage: docs of its module)."""

    ingest: Ingest
    localise: Localiser
    on_track: TrackPosition
    perceive: Perceive
    control: Controller
    safety: Safety
    score: RunScore
    log: LogEmit | NoLog
    view: StatusEmit
    end: RunEnd

    @classmethod
    def for_run(cls, setup: DriveSetup, backend: Backend, clock: TickClock, log: RunLog | None, geo: Geo | None,
                status: Callable[[dict[str, Any]], None] | None) -> Stages:
        cfg, veh, reactive = setup.cfg, setup.vehicle, setup.mode == "reactive"
        max_shaft_rad = math.radians(veh.max_steer_shaft_deg)
        frame = TrackFrame(setup.track)
        control: Controller = (
            GapControl(cfg.ftg, veh.steering_ratio, max_shaft_rad, setup.max_speed_mps) if reactive
            else PursuitControl(setup.raceline, cfg.pursuit, max_shaft_rad, setup.max_speed_mps))
        safety = Safety(cfg.safety, watched_sensors(setup.mode, backend.needs), setup.max_speed_mps)
        perceive = Perceive(setup.perception if reactive else None)
        score = RunScore(frame, setup.raceline, setup.max_speed_mps)
        emit = NoLog() if log is None else LogEmit(log, geo, setup.log_raw, clock.period_us, safety,
                                                          perceive, score)
        end = RunEnd(setup.laps, setup.duration_s, backend.end_s, setup.raceline.lap_time_s(setup.max_speed_mps))
        return cls(Ingest(), Localiser(cfg.ekf, (veh.gnss.antenna_x_m, veh.gnss.antenna_y_m),
                                       cfg.safety.gnss_max_age_s),
                   TrackPosition(frame, veh), perceive, control, safety, score, emit,
                   StatusEmit(status, setup.laps, score, safety), end)

    def tick(self, k: int, t_s: float, backend: Backend, clock: TickClock) -> Tick:
        """One tick at loop time ``t_s``: every stage once, in order."""
        samples = backend.advance(t_s)
        clock.work_started()
        inputs = self.ingest(samples)
        pose = self.localise(inputs.samples, t_s)
        truth = backend.truth() if backend.has_ground_truth else None
        judged = pose if truth is None else truth
        placement = self.on_track(judged, (pose.x_m, pose.y_m))
        perceived = self.perceive(inputs.frame)
        proposal = self.control(pose, perceived, self.safety.held_steer_deg)
        verdict = self.safety(t_s, proposal, pose, placement, inputs.seen + pose.seen, backend)
        latency_s = clock.work_done()
        self.safety.deadline(latency_s > clock.period_s)
        score = self.score(t_s, judged, truth is not None or pose.localised, placement,
                           self.log.wants_xte(k, truth is not None) or self.view.wants_xte(k))
        tick = Tick(k, t_s, inputs.samples, pose, truth, judged, perceived, proposal, verdict, latency_s, score)
        self.log(tick)
        self.view(tick)
        return tick


def run(setup: DriveSetup, backend: Backend, log: RunLog | None = None, geo: Geo | None = None,
        should_stop: Callable[[], bool] | None = None,
        status: Callable[[dict[str, Any]], None] | None = None) -> RunResult:
    """Drive until ``laps`` laps, ``duration_s``, a latched stop at standstill, ``should_stop()`` or an exception.

    ``log``: a :class:`av4ev_cli.log.run_log.RunLog` (None: no log); ``geo``: local metres to latitude,
    longitude, altitude for ``/gnss/fix``; ``status`` (the live view) gets a small dict every 10 ticks.
    """
    clock = TickClock(setup.rate_hz, setup.realtime)
    stages = Stages.for_run(setup, backend, clock, log, geo, status)
    clock.start()
    stages.log.scene(setup.track, setup.raceline)
    k, t_s, ended = 0, 0.0, None
    try:
        while ended is None:
            raise_swallowed()  # a Ctrl-C a finaliser dropped still stops the kart
            t_s = clock.t_s(k)
            clock.wait(t_s)
            tick = stages.tick(k, t_s, backend, clock)
            ended = stages.end(t_s, tick.score.lap_done, stages.score.laps.laps, stages.safety.geofence_latched,
                               tick.judged.speed_mps)
            if ended is None and should_stop is not None and should_stop():
                ended = "interrupted"
                stages.safety.operator_stop(t_s)
            k += 1
    finally:
        stages.safety.stop_on_exit(backend)
        stages.log.exit(t_s, setup.cfg.safety.stop_repeats, stages.safety.held_steer_deg)
    assert ended is not None
    cross_track_m = stages.score.fill_cross_track()
    summary = run_summary(setup, backend.name, ended, stages.score, stages.safety, t_s, clock.wall_s(),
                          clock.latencies_s, cross_track_m)
    return RunResult(summary, stages.score.trace, stages.score.laps, stages.score.off_track.least_margin_m)
