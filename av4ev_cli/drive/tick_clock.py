"""The loop's clock: tick k is at k periods (whole microseconds, so runs repeat exactly), paced to the wall
clock with ``--realtime``; and each tick's work timed, from its samples to its command (s)."""

from __future__ import annotations

import time


class TickClock:
    """Ticks at ``rate_hz``; ``realtime``: wait for the wall clock (the simulator; the kart waits by itself)."""

    def __init__(self, rate_hz: float, realtime: bool) -> None:
        self.period_us = round(1e6 / rate_hz)
        self.period_s = self.period_us / 1e6
        self.realtime = realtime
        self.latencies_s: list[float] = []
        self.start()

    def start(self) -> None:
        """Tick 0 is now on the wall clock."""
        self.wall0_s = self._work0_s = time.perf_counter()

    def t_s(self, k: int) -> float:
        """Loop time of tick ``k`` (s)."""
        return k * self.period_us / 1e6

    def wait(self, t_s: float) -> None:
        if self.realtime:
            lag_s = self.wall0_s + t_s - time.perf_counter()
            if lag_s > 0:
                time.sleep(lag_s)

    def work_started(self) -> None:
        self._work0_s = time.perf_counter()

    def work_done(self) -> float:
        """Seconds since :meth:`work_started` (kept for the summary's p99)."""
        latency_s = time.perf_counter() - self._work0_s
        self.latencies_s.append(latency_s)
        return latency_s

    def wall_s(self) -> float:
        return time.perf_counter() - self.wall0_s
