"""Laps at the start/finish line (the first centre-line point, across the track) and 3 sector times.

Progress is the arc length of the nearest centre-line point; a lap ends when progress wraps from
the last quarter of the lap to the first, a sector when it passes 1/3 or 2/3 of the length going
forward. Times are seconds on the loop's clock; the first lap starts at ``start_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.drive.geofence import TrackFrame


@dataclass
class LapCounter:
    frame: TrackFrame
    start_s: float = 0.0
    lap_times_s: list[float] = field(default_factory=list)
    sector_times_s: list[list[float]] = field(default_factory=list)
    _prev: float | None = None
    _lap_start: float | None = None
    _sector_start: float | None = None
    _sectors: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._lap_start = self._sector_start = self.start_s
        L = self.frame.length_m  # noqa: N806
        self._bounds = (L / 3.0, 2.0 * L / 3.0)

    @property
    def laps(self) -> int:
        return len(self.lap_times_s)

    def progress_m(self, x_m: float, y_m: float) -> float:
        i, _ = self.frame.locate(np.array([[x_m, y_m]]))
        return float(self.frame.s[int(i[0])])

    def update(self, t_s: float, x_m: float, y_m: float) -> bool:
        """Feed a position; True if a lap was completed."""
        return self.update_s(t_s, self.progress_m(x_m, y_m))

    def update_s(self, t_s: float, s: float) -> bool:
        """Feed the progress (arc length, m) at ``t_s``; True if a lap was completed."""
        prev, self._prev = self._prev, s
        if prev is None:
            return False
        L = self.frame.length_m  # noqa: N806
        assert self._lap_start is not None and self._sector_start is not None
        if prev > 0.75 * L and s < 0.25 * L:
            self._sectors.append(t_s - self._sector_start)
            self.lap_times_s.append(t_s - self._lap_start)
            self.sector_times_s.append(self._sectors[-3:] if len(self._sectors) >= 3 else list(self._sectors))
            self._sectors = []
            self._lap_start = self._sector_start = t_s
            return True
        for b in self._bounds:
            if prev < b <= s and s - prev < 0.25 * L:
                self._sectors.append(t_s - self._sector_start)
                self._sector_start = t_s
        return False
