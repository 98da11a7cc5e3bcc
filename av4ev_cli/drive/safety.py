"""Stage 4 of a tick, safety: whether the proposal may go out, and sending what does.

The watchdog (:mod:`av4ev_cli.drive.watchdog`) gets the sensors seen fresh this tick; a localised EKF
position more than ``geofence_margin_m`` outside the edges latches ``geofence``; a gap-less scan
(``no-gap``) and a disarmed kart (``disarmed``) are held like any other cause. The first stop disarms the
backend (the kart then waits for the operator). A stop is speed 0 with the steering held; the hard speed
cap comes last. Times are the loop's clock (s); steering the shaft angle (deg, left +).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.control import Proposal
from av4ev_cli.drive.drive_config import SafetyConfig
from av4ev_cli.drive.localise import PoseEstimate
from av4ev_cli.drive.track_position import Placement
from av4ev_cli.drive.watchdog import Command, Watchdog, cap_speed, stop_command


def watched_sensors(mode: str, backend_needs: tuple[str, ...]) -> tuple[str, ...]:
    """The sensors the watchdog keeps fresh: the camera and the MCS in reactive; GNSS, the MCS and what the
    backend adds (the kart's heading) in pursuit."""
    return ("camera", "mcs") if mode == "reactive" else ("gnss", "mcs", *backend_needs)


@dataclass(slots=True)
class Verdict:
    """What went out, whether it is a stop and why; ``event`` "stop" when a stop began this tick, "resume"
    when one ended, else None."""

    command: Command
    stopped: bool
    causes: list[str]
    event: str | None = None


class Safety:
    """The watchdog over the sensors the mode ``needs``, the steering last sent, and the run's stops (the
    summary's ``stops``: ``reason``, ``t_s``)."""

    def __init__(self, cfg: SafetyConfig, needs: tuple[str, ...], max_speed_mps: float) -> None:
        self.cfg, self.needs, self.max_speed_mps = cfg, needs, max_speed_mps
        self.watchdog = Watchdog(cfg, needs)
        self.held_steer_deg = 0.0  # the steering last sent: every stop holds it
        self.stopped = False
        self.stops: list[dict[str, Any]] = []

    def __call__(self, t_s: float, proposal: Proposal, pose: PoseEstimate, placement: Placement,
                 seen: list[tuple[str, float]], backend: Backend) -> Verdict:
        """Judge the proposal at ``t_s`` and send the command to ``backend``."""
        watchdog = self.watchdog
        for sensor, sample_t_s in seen:
            watchdog.seen(sensor, sample_t_s)
        if pose.localised and placement.estimate_outside_m > self.cfg.geofence_margin_m:
            watchdog.latch("geofence", t_s)
        own = ("no-gap",) if proposal.no_gap else ()
        stopped, causes = watchdog.update(t_s, also=own)
        if stopped and causes and not self.stopped:
            backend.disarm()  # the kart: resuming needs the operator to arm again
        if not backend.armed:  # after the disarm, so that the first stop names it
            stopped, causes = watchdog.update(t_s, also=(*own, "disarmed"))
        command = cap_speed(stop_command(self.held_steer_deg) if stopped else proposal.command, self.max_speed_mps)
        backend.send(command.steer_deg, command.speed_mps)
        self.held_steer_deg = command.steer_deg
        event = None
        if stopped and not self.stopped:
            event = "stop"
            self.stops.append({"reason": ",".join(causes) if causes else "held", "t_s": round(t_s, 3)})
        elif self.stopped and not stopped:
            event = "resume"
        self.stopped = stopped
        return Verdict(command, stopped, causes, event)

    def deadline(self, missed: bool) -> None:
        """The tick's work took longer than its period (``missed_deadlines`` in a row stop the kart)."""
        self.watchdog.deadline(missed)

    def ages_s(self, t_s: float) -> dict[str, float]:
        """The age (s) of each needed sensor's last fresh sample."""
        return {sensor: self.watchdog.age_s(sensor, t_s) for sensor in self.needs}

    @property
    def geofence_latched(self) -> bool:
        return "geofence" in self.watchdog.latched

    def operator_stop(self, t_s: float) -> None:
        """The operator ended the run (space bar, q)."""
        self.stops.append({"reason": "operator", "t_s": round(t_s, 3)})

    def stop_on_exit(self, backend: Backend) -> None:
        """On every way out of the loop: the stop, ``stop_repeats`` times, the steering held."""
        for _ in range(self.cfg.stop_repeats):
            backend.stop(self.held_steer_deg)
