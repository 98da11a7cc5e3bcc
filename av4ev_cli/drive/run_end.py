"""When a run ends, checked after each tick: the laps asked for, ``--duration`` or the end of a replayed
log (else a generous time limit), or standing still for 2 s after the geofence latched.

The words are the summary's ``ended``: laps, duration, end-of-log, time-limit, geofence (the driver adds
interrupted, for the operator's stop). Times are the loop's clock (s).
"""

from __future__ import annotations

STANDSTILL_MPS = 0.05  # slower than this counts as standing still
STANDSTILL_S = 2.0  # after the geofence: this long standing still ends the run


class RunEnd:
    """``laps`` wanted (unless ``duration_s``), the time limit, and the backend's ``end_s`` (a replay's)."""

    def __init__(self, laps: int, duration_s: float | None, end_s: float | None, lap_time_s: float) -> None:
        self.laps, self.duration_s, self.end_s = laps, duration_s, end_s
        if end_s is not None:
            self.limit_s = float(end_s) if duration_s is None else min(float(end_s), duration_s)
        elif duration_s is not None:
            self.limit_s = duration_s
        else:  # ``lap_time_s``: the race line's profile lap time at the cap
            self.limit_s = laps * 2.0 * lap_time_s + 60.0
        self.standstill_since_s: float | None = None

    def __call__(self, t_s: float, lap_done: bool, laps_done: int, geofence: bool, speed_mps: float) -> str | None:
        """Why the run ends after this tick, or None to go on."""
        if lap_done and self.duration_s is None and laps_done >= self.laps:
            return "laps"
        if t_s >= self.limit_s:
            if self.end_s is not None and t_s >= self.end_s:
                return "end-of-log"
            return "duration" if self.duration_s is not None else "time-limit"
        if geofence and abs(speed_mps) < STANDSTILL_MPS:
            if self.standstill_since_s is None:
                self.standstill_since_s = t_s
            if t_s - self.standstill_since_s > STANDSTILL_S:
                return "geofence"
        return None
