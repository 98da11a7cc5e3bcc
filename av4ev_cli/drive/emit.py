"""Stage 5 of a tick, emit: what the tick took in and decided goes to the run's log and the live view.

The log (:class:`av4ev_cli.log.run_log.RunLog`, docs/drive.md "The log"): every tick ``/drive/command`` and
the EKF pose once it has one; the inputs as they came (``/mcs/feedback``, ``/gnss/fix`` through ``geo``,
with ``--log-raw`` also ``/raw/imu``, ``/raw/gnss`` and every camera frame); each scan and its image (the
image decimated); stop and resume events on ``/drive/watchdog``; every 5th tick ``/drive/timing``, the
simulator's ``/sim/truth`` and the lookahead point. The static scene (the edges and the race line, entity
``track`` on ``/scene``) goes out at the start and again at the first tick of every second of loop time, so a
viewer that seeks or connects late draws the track within a second. The live view gets a status dict every
10th tick.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from av4ev_cli.drive.control import Proposal
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.perceive import Perceive, Perceived
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.run_score import RunScore, Score
from av4ev_cli.drive.safety import Safety, Verdict
from av4ev_cli.drive.samples import CameraFrame, GnssFix, GroundTruth, ImuSample, McsFeedback, Sample
from av4ev_cli.track import Track

if TYPE_CHECKING:
    from av4ev_cli.log.run_log import RunLog

Geo = Callable[[float, float], tuple[float, float, float]]  # local (x_m, y_m) -> (lat_deg, lon_deg, alt_m)
EDGE_RGB, LINE_RGB = (0.5, 0.5, 0.5), (0.1, 0.6, 1.0)  # mid grey: seen on a light and a dark background
LOG_EVERY, STATUS_EVERY = 5, 10  # ticks between the log's decimated records, between status dicts
SCENE_PERIOD_S = 1.0  # the static scene again every second of loop time (what viewers expect of static data)
Lines = dict[str, tuple[np.ndarray, tuple[float, float, float]]]  # name -> ((N, 2) points in map, rgb)


@dataclass(slots=True)
class Tick:
    """What one tick produced: ``judged`` is the pose the run is scored by (``truth`` when there is one)."""

    k: int
    t_s: float
    samples: list[Sample]
    pose: PoseEstimate
    truth: GroundTruth | None
    judged: GroundTruth
    perceived: Perceived | None
    proposal: Proposal
    verdict: Verdict
    latency_s: float
    score: Score


class LogEmit:
    """Writes ticks to ``log``; ``raw`` (``--log-raw``) adds every input at full rate."""

    def __init__(self, log: RunLog, geo: Geo | None, raw: bool, period_us: int, safety: Safety,
                 perceive: Perceive, score: RunScore | None = None) -> None:
        self.log, self.geo, self.raw, self.period_us = log, geo, raw, period_us
        self.safety, self.perceive, self.score = safety, perceive, score
        self.lap_events = 0  # of score.laps.events, those logged
        self.static_lines: Lines | None = None
        self.next_scene_s = math.inf

    def wants_xte(self, k: int, has_truth: bool) -> bool:
        return has_truth and k % LOG_EVERY == 0

    def scene(self, track: Track, line: RaceLine) -> None:
        """The static scene at t = 0, sent again every :data:`SCENE_PERIOD_S` by the ticks."""
        left, right = track.edges()
        self.static_lines = {"left": (left, EDGE_RGB), "right": (right, EDGE_RGB), "raceline": (line.xy_m, LINE_RGB)}
        self.log.scene_static(0.0, self.static_lines)
        self.next_scene_s = SCENE_PERIOD_S

    def __call__(self, tick: Tick) -> None:
        if self.static_lines is not None and tick.t_s >= self.next_scene_s:
            self.log.scene_static(tick.t_s, self.static_lines)
            self.next_scene_s = (math.floor(tick.t_s / SCENE_PERIOD_S) + 1) * SCENE_PERIOD_S
        self.inputs(tick.samples, tick.t_s)
        if tick.perceived is not None:
            self.scan(tick.perceived)
        self.safety_event(tick.t_s, tick.verdict)
        self.decisions(tick)
        if self.score is not None:
            self.lap(tick)
        self.log.maybe_flush()

    def inputs(self, samples: list[Sample], received_s: float) -> None:
        """The tick's samples as they came (the frames already seen are not among them)."""
        log, raw = self.log, self.raw
        for sample in samples:
            if isinstance(sample, ImuSample):
                if raw:
                    log.record("/raw/imu", sample.t_s, {"yaw_rad": sample.yaw_rad,
                                                        "yaw_rate_radps": sample.yaw_rate_radps})
            elif isinstance(sample, McsFeedback):
                log.record("/mcs/feedback", sample.t_s, {"speed_mps": sample.speed_mps, "steer_deg": sample.steer_deg})
            elif isinstance(sample, GnssFix):
                self.fix(sample)
            elif isinstance(sample, CameraFrame) and raw:
                log.raw_image(sample.t_s, sample.image, received_s=received_s)

    def fix(self, fix: GnssFix) -> None:
        if self.raw:
            self.log.record("/raw/gnss", fix.t_s, {"x_m": fix.x_m, "y_m": fix.y_m, "sigma_m": fix.sigma_m,
                                                   "quality": fix.quality})
        if self.geo is not None and math.isfinite(fix.x_m) and math.isfinite(fix.y_m):
            lat_deg, lon_deg, alt_m = self.geo(fix.x_m, fix.y_m)
            self.log.gnss(fix.t_s, lat_deg, lon_deg, alt_m, fix.sigma_m)

    def scan(self, perceived: Perceived) -> None:
        frame, scan = perceived.frame, perceived.scan
        self.log.scan(frame.t_s, scan.angles_rad, scan.ranges_m, self.perceive.reference_offset_m)
        self.log.image(frame.t_s, frame.image)

    def safety_event(self, t_s: float, verdict: Verdict) -> None:
        if verdict.event == "stop":
            self.log.record("/drive/watchdog", t_s, {"event": "stop", "causes": verdict.causes})
        elif verdict.event == "resume":
            self.log.record("/drive/watchdog", t_s, {"event": "resume"})

    def decisions(self, tick: Tick) -> None:
        """The pose, the command; every 5th tick the timing, the truth and the lookahead point."""
        log, t_s, pose, command = self.log, tick.t_s, tick.pose, tick.verdict.command
        if pose.initialised:
            log.pose(t_s, pose.x_m, pose.y_m, pose.yaw_rad)
        log.record("/drive/command", t_s, {"steer_deg": command.steer_deg, "speed_mps": command.speed_mps,
                                           "stopped": tick.verdict.stopped})
        if tick.k % LOG_EVERY:
            return
        log.record("/drive/timing", t_s, {"latency_ms": tick.latency_s * 1e3, "period_ms": self.period_us / 1e3,
                                          "ages_s": self.safety.ages_s(t_s)})
        truth = tick.truth
        if truth is not None:
            log.record("/sim/truth", t_s, {"x_m": truth.x_m, "y_m": truth.y_m, "yaw_rad": truth.yaw_rad,
                                           "speed_mps": truth.speed_mps, "xte_m": tick.score.xte_m})
        target = tick.proposal.target_xy_m
        if target is not None:
            log.lookahead(t_s, target[0], target[1])

    def lap(self, tick: Tick) -> None:
        """``/lap``: the lap and sector lines crossed this tick; ``/lap/delta``: the judged pose on the lap."""
        assert self.score is not None
        laps, log = self.score.laps, self.log
        for ev in laps.events[self.lap_events:]:
            log.record("/lap", ev.t_s, {"event": ev.kind, "lap": ev.lap, "sector": ev.sector, "time_s": ev.time_s,
                                        "interpolated": ev.interpolated})
        self.lap_events = len(laps.events)
        if not tick.score.judged:
            return
        now, judged = self.score.delta.now, tick.judged
        log.record("/lap/delta", tick.t_s, {
            "lap": laps.lap_in_progress, "progress_m": tick.score.progress_m, "distance_m": now.distance_m,
            "x_m": judged.x_m, "y_m": judged.y_m, "speed_mps": judged.speed_mps, "lateral_m": now.lateral_m,
            "delta_best_s": now.delta_best_s, "delta_plan_s": now.delta_plan_s})

    def exit(self, t_s: float, stops_sent: int, steer_deg: float) -> None:
        """The way out: the stops sent and the steering they held (never masking why the loop ends)."""
        with contextlib.suppress(Exception):
            self.log.record("/drive/watchdog", t_s, {"event": "exit", "stops_sent": stops_sent,
                                                     "steer_deg": steer_deg})


class NoLog:
    """The emit stage of a run without a log (tests, benchmarks): nothing to write."""

    def wants_xte(self, k: int, has_truth: bool) -> bool:
        return False

    def scene(self, track: Track, line: RaceLine) -> None:
        pass

    def __call__(self, tick: Tick) -> None:
        pass

    def exit(self, t_s: float, stops_sent: int, steer_deg: float) -> None:
        pass


class StatusEmit:
    """Hands ``status`` (the live view) a small dict of the run every 10th tick; ``laps`` the laps asked for."""

    def __init__(self, status: Callable[[dict[str, Any]], None] | None, laps: int, score: RunScore,
                 safety: Safety) -> None:
        self.status, self.laps, self.score, self.safety = status, laps, score, safety

    def wants_xte(self, k: int) -> bool:
        return self.status is not None and k % STATUS_EVERY == 0

    def __call__(self, tick: Tick) -> None:
        if self.status is None or tick.k % STATUS_EVERY:
            return
        laps, verdict = self.score.laps, tick.verdict
        self.status({"t_s": tick.t_s, "lap": laps.laps + 1, "laps": self.laps, "lap_times_s": laps.lap_times_s,
                     "sectors_s": laps.sector_times_s[-1] if laps.sector_times_s else [],
                     "speed_mps": tick.judged.speed_mps, "steer_deg": verdict.command.steer_deg,
                     "cmd_speed_mps": verdict.command.speed_mps, "ages_s": self.safety.ages_s(tick.t_s),
                     "latency_ms": tick.latency_s * 1e3, "stopped": verdict.stopped, "causes": verdict.causes,
                     "xte_m": tick.score.xte_m, "off_track": self.score.off_track.events,
                     "delta_best_s": self.score.delta.now.delta_best_s,
                     "delta_plan_s": self.score.delta.now.delta_plan_s})
