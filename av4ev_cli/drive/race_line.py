"""The race line a run follows (local ENU m, driving order, speeds in m/s): :class:`RaceLine`, read from a
CSV, taken from the track file's ``raceline`` block, or optimised now (:func:`race_line_for`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from av4ev_cli.drive.line_fit import refuse_misfit
from av4ev_cli.errors import InputError
from av4ev_cli.polyline import segment_lengths
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle


@dataclass(frozen=True, eq=False)
class RaceLine:
    """A race line: points (N, 2) in driving order, speeds (N,), closed or not."""

    xy_m: np.ndarray
    v_mps: np.ndarray
    closed: bool = True

    @classmethod
    def from_xyv(cls, xyv: np.ndarray, closed: bool, where: str = "raceline") -> RaceLine:
        a = np.asarray(xyv, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3 or len(a) < 3:
            raise InputError(f"expected at least 3 rows of x, y, v, got shape {a.shape}", where)
        if not np.isfinite(a).all():
            raise InputError("race line has non-finite values", where)
        if (a[:, 2] < 0).any():
            raise InputError("race line speeds must be >= 0", where)
        if closed and len(a) > 3 and math.hypot(*(a[-1, :2] - a[0, :2])) < 1e-6:
            a = a[:-1]
        keep = np.concatenate([[True], np.hypot(*np.diff(a[:, :2], axis=0).T) > 1e-6])
        a = a[keep]
        return cls(a[:, :2].copy(), a[:, 2].copy(), closed)

    @property
    def n(self) -> int:
        return len(self.xy_m)

    @property
    def ds_m(self) -> np.ndarray:
        return segment_lengths(self.xy_m, self.closed)

    @property
    def length_m(self) -> float:
        return float(self.ds_m.sum())

    def lap_time_s(self, cap_mps: float | None = None) -> float:
        """Profile lap time (s): each segment at the mean of its end speeds, capped."""
        v = self.v_mps if cap_mps is None else np.minimum(self.v_mps, cap_mps)
        v2 = np.roll(v, -1) if self.closed else v[1:]
        v1 = v if self.closed else v[:-1]
        vm = np.maximum(0.5 * (v1 + v2), 1e-3)
        return float(np.sum(self.ds_m / vm))

    def nearest(self, x_m: float, y_m: float) -> int:
        return int(np.argmin(np.hypot(self.xy_m[:, 0] - x_m, self.xy_m[:, 1] - y_m)))


def read_raceline_csv(path: Path, closed: bool = True) -> RaceLine:
    """A race line with speeds: a TUM trajectory CSV (``s; x; y; psi; kappa; vx; ax``) or ``x,y,v`` rows
    (read by :func:`av4ev_cli.raceline.line_csv.read_line_csv`)."""
    from av4ev_cli.raceline.line_csv import read_line_csv

    line = read_line_csv(path)
    if line.v_mps is None:
        raise InputError("no speeds: expected a TUM trajectory (vx_mps) or x,y,v rows, as optimize-raceline "
                         "writes", str(path))
    return RaceLine.from_xyv(np.column_stack([line.xy_m, line.v_mps]), closed, str(path))


def race_line_for(track: Track, vehicle: Vehicle, path: Path | None, max_speed_mps: float) -> tuple[RaceLine, str]:
    """(race line, where it came from): the CSV, the track file's ``raceline``, or an optimisation.

    A given line (the CSV, the track file's) that does not fit the track is refused (InputError:
    :func:`av4ev_cli.drive.line_fit.refuse_misfit`): off the track, away from the start line, open on a closed
    track, or the wrong way round.
    """
    half_width_m = vehicle.width_m / 2
    if path is not None:
        line = read_raceline_csv(Path(path), track.closed)
        refuse_misfit(track, line.xy_m, line.closed, half_width_m, str(path))
        return line, str(path)
    if track.raceline is not None:
        line = RaceLine.from_xyv(track.raceline, track.closed, "raceline")
        refuse_misfit(track, line.xy_m, line.closed, half_width_m, "the track file's raceline")
        return line, "track"
    from av4ev_cli.raceline import optimize

    res = optimize(track, vehicle, max_speed_mps=max_speed_mps)
    return RaceLine.from_xyv(res.xyv(), track.closed, "raceline"), "optimised"
