"""Safety: sensor ages, missed deadlines and latched causes decide whether the kart must stop.

A stop is speed 0 with the steering held (:func:`stop_command`). The watchdog names every cause
that holds at time t (``gnss-stale``, ``camera-stale``, ``mcs-stale``, ``heading-stale`` (the kart's IMU or
dual-antenna heading), ``deadlines``, and latched
ones such as ``geofence``, and the loop's own: ``no-gap``, ``disarmed``); the kart resumes only after
``resume_after_s`` with no cause.
Times are seconds on the loop's clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from av4ev_cli.drive.drive_config import SafetyConfig

SENSOR_LIMITS = {"gnss": "gnss_max_age_s", "camera": "camera_max_age_s", "mcs": "mcs_max_age_s",
                 "heading": "heading_max_age_s"}


@dataclass(frozen=True)
class Command:
    """What goes to the MCS: steering-shaft angle (deg, left +) and desired speed (m/s)."""

    steer_deg: float
    speed_mps: float


def stop_command(held_steer_deg: float) -> Command:
    """Speed 0, steering held where it was."""
    return Command(held_steer_deg, 0.0)


def cap_speed(cmd: Command, max_speed_mps: float) -> Command:
    """The hard cap, applied last: |speed| <= max_speed_mps; NaN becomes a stop."""
    v = cmd.speed_mps
    if not math.isfinite(v):
        v = 0.0
    v = max(-max_speed_mps, min(max_speed_mps, v))
    steer = cmd.steer_deg if math.isfinite(cmd.steer_deg) else 0.0
    return Command(steer, v)


@dataclass
class Watchdog:
    """Ages of the sensors a mode ``needs`` and the run of missed deadlines."""

    cfg: SafetyConfig = field(default_factory=SafetyConfig)
    needs: tuple[str, ...] = ("gnss", "mcs")
    last_s: dict[str, float] = field(default_factory=dict)
    missed_in_row: int = 0
    latched: dict[str, float] = field(default_factory=dict)  # cause -> time it was raised
    _clear_since: float | None = None
    stopped: bool = False

    def seen(self, sensor: str, t_s: float) -> None:
        """A fresh, valid sample of ``sensor`` taken at ``t_s``."""
        if t_s > self.last_s.get(sensor, -math.inf):
            self.last_s[sensor] = t_s

    def deadline(self, missed: bool) -> None:
        self.missed_in_row = self.missed_in_row + 1 if missed else 0

    def latch(self, cause: str, t_s: float) -> None:
        self.latched.setdefault(cause, t_s)

    def age_s(self, sensor: str, t_s: float) -> float:
        return t_s - self.last_s.get(sensor, -math.inf)

    def causes(self, t_s: float, start_s: float = 0.0) -> list[str]:
        """Every cause of a stop at ``t_s``; sensors never seen count from ``start_s``."""
        out = []
        for sensor in self.needs:
            limit = getattr(self.cfg, SENSOR_LIMITS[sensor])
            last = self.last_s.get(sensor, start_s)
            if t_s - last > limit:
                out.append(f"{sensor}-stale")
        if self.missed_in_row >= self.cfg.missed_deadlines:
            out.append("deadlines")
        out.extend(self.latched)
        return out

    def update(self, t_s: float, start_s: float = 0.0, also: Sequence[str] = ()) -> tuple[bool, list[str]]:
        """(must stop, causes now). Once stopped, it stays so until ``resume_after_s`` without a cause.

        ``also``: causes the loop found itself this tick (``no-gap``, ``disarmed``), held the same way.
        """
        causes = self.causes(t_s, start_s)
        causes.extend(c for c in also if c not in causes)
        if causes:
            self.stopped = True
            self._clear_since = None
        elif self.stopped:
            if self._clear_since is None:
                self._clear_since = t_s
            if t_s - self._clear_since >= self.cfg.resume_after_s:
                self.stopped = False
                self._clear_since = None
        return self.stopped, causes
