"""``av4ev laps --csv``: every lap resampled on the distance along the race line, written with files.py's
atomic writer. Columns: source, lap, s_m (distance along the race line from the start/finish line), t_s
(time into the lap), x_m, y_m (local ENU), speed_mps, delta_s (against the reference, + slower), lateral_m
(offset from the race line, left +)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from av4ev_cli.analysis.lap_table import Lap, RunLaps
from av4ev_cli.analysis.report import Reference
from av4ev_cli.files import atomic_write_text

CSV_STEP_M = 1.0
CSV_COLUMNS = ("source", "lap", "s_m", "t_s", "x_m", "y_m", "speed_mps", "delta_s", "lateral_m")


def resampled(lap: Lap, ref: Reference, length_m: float, step_m: float = CSV_STEP_M) -> np.ndarray:
    """(K, 7) rows s, t, x, y, speed, delta, lateral of ``lap`` every ``step_m`` from 0 to the lap's end."""
    s = np.append(np.arange(0.0, length_m, step_m), length_m)
    t = lap.profile.at(s)
    d = np.maximum.accumulate(lap.d_m) if len(lap.d_m) else np.zeros(1)

    def at(values: np.ndarray) -> np.ndarray:
        if len(values) == 0:
            return np.full(len(s), np.nan)
        ok = np.isfinite(values)
        return np.interp(s, d[ok], values[ok]) if ok.any() else np.full(len(s), np.nan)

    return np.column_stack([s, t, at(lap.x_m), at(lap.y_m), at(lap.speed_mps), t - ref.profile.at(s),
                            at(lap.lateral_m)])


def csv_text(runs: list[RunLaps], ref: Reference, length_m: float) -> str:
    """The CSV of every lap of every run."""
    out = io.StringIO()
    out.write(",".join(CSV_COLUMNS) + "\n")
    for run in runs:
        name = Path(run.trace.where).name.replace(",", "_")
        for lap in run.laps:
            for row in resampled(lap, ref, length_m):
                out.write(f"{name},{lap.number}," + ",".join("" if not np.isfinite(v) else f"{v:.3f}" for v in row)
                          + "\n")
    return out.getvalue()


def write_csv(path: Path, runs: list[RunLaps], ref: Reference, length_m: float) -> None:
    """Write :func:`csv_text` to ``path`` atomically (checked beforehand with files.check_output)."""
    atomic_write_text(path, csv_text(runs, ref, length_m))
