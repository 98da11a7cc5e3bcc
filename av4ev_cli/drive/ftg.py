"""Follow-the-gap on the perception scan (the paper's reactive mode, errata fixed).

A gap is a run of rays whose range s_k >= eps; unseen space counts as blocked (a ray that leaves
the camera's view is as long as the part seen, one never seen has range 0). The middle ray of the
largest gap gives the road-wheel angle; the shaft command is steering_ratio times it, clipped.
Speed: v = vmax - (|delta| / deltamax)(vmax - vmin), clipped to [vmin, vmax], with delta the shaft
angle (rad) -- the paper's v = vmin + (delta / deltamax)(...) sped up in turns. No gap: stop.
Angles: counter-clockwise from the heading (left +), radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from av4ev_cli.drive.drive_config import FtgConfig


@dataclass(frozen=True)
class GapOutput:
    """Shaft angle (rad), speed (m/s), the gap's rays [start, end) and its middle; ``found`` False: stop."""

    shaft_rad: float
    speed_mps: float
    found: bool
    start: int = -1
    end: int = -1
    middle: int = -1


def free_ranges(ranges_m: np.ndarray) -> np.ndarray:
    """Scan ranges with never-seen rays (NaN) as 0 m: unseen space is blocked."""
    r = np.asarray(ranges_m, dtype=float)
    return np.where(np.isfinite(r), r, 0.0)


def largest_gap(open_: np.ndarray) -> tuple[int, int]:
    """[start, end) of the longest run of True (the first of equal ones); (-1, -1) if none."""
    o = np.asarray(open_, dtype=bool)
    if not o.any():
        return -1, -1
    d = np.diff(np.concatenate([[0], o.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


def follow_the_gap(ranges_m: np.ndarray, angles_rad: np.ndarray, cfg: FtgConfig, steering_ratio: float,
                   max_shaft_rad: float) -> GapOutput:
    """The command for one scan (see the module docstring)."""
    s = free_ranges(ranges_m)
    a, b = largest_gap(s >= cfg.eps_m)
    if a < 0 or b - a < cfg.min_gap_rays:
        return GapOutput(0.0, 0.0, False)
    mid = (a + b - 1) // 2
    wheel = float(angles_rad[mid]) if (b - a) % 2 == 1 else 0.5 * float(angles_rad[mid] + angles_rad[mid + 1])
    shaft = min(max(steering_ratio * wheel, -max_shaft_rad), max_shaft_rad)
    v = cfg.vmax_mps - abs(shaft) / cfg.deltamax_rad * (cfg.vmax_mps - cfg.vmin_mps)
    v = min(max(v, cfg.vmin_mps), cfg.vmax_mps)
    return GapOutput(shaft, v, True, a, b, mid)
