"""The run's summary (``av4ev drive --json``, docs/drive.md "JSON summary"): how it ended, the laps, the
off-track events and cross-track error of the judged pose, the stops, and how fast the loop ran."""

from __future__ import annotations

from typing import Any

import numpy as np

from av4ev_cli.drive.drive_setup import DriveSetup
from av4ev_cli.drive.run_score import RunScore
from av4ev_cli.drive.safety import Safety


def _rounded(values: list[float], digits: int = 3) -> list[float]:
    return [round(v, digits) for v in values]


def run_summary(setup: DriveSetup, backend_name: str, ended: str, score: RunScore, safety: Safety, sim_s: float,
                wall_s: float, latencies_s: list[float], cross_track_m: np.ndarray) -> dict[str, Any]:
    """``cross_track_m``: the judged pose's distance to the race line at each tick (NaN without a pose)."""
    veh, laps, off_track = setup.vehicle, score.laps, score.off_track
    xte_m = cross_track_m[np.isfinite(cross_track_m)]
    return {
        "mode": setup.mode,
        "backend": backend_name,
        "ended": ended,
        "laps_completed": laps.laps,
        "lap_times_s": _rounded(laps.lap_times_s),
        "sector_times_s": [_rounded(lap) for lap in laps.sector_times_s],
        "raceline_lap_time_s": round(setup.raceline.lap_time_s(setup.max_speed_mps), 3),
        "off_track_events": off_track.events,
        "max_outside_m": round(off_track.max_outside_m, 3),
        "footprint_m": {"length_m": veh.length_m, "width_m": veh.width_m, "rear_overhang_m": veh.rear_overhang_m},
        "max_cross_track_error_m": round(float(xte_m.max()), 4) if len(xte_m) else None,
        "rms_cross_track_error_m": round(float(np.sqrt(np.mean(xte_m**2))), 4) if len(xte_m) else None,
        "stops": safety.stops,
        "sim_time_s": round(sim_s, 3),
        "wall_time_s": round(wall_s, 3),
        "sim_speed_factor": round(sim_s / wall_s, 2) if wall_s > 0 else None,
        "loop_latency_p99_ms": round(float(np.percentile(latencies_s, 99)) * 1e3, 3) if latencies_s else None,
        "max_speed_mps": setup.max_speed_mps,
    }
