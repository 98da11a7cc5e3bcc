"""What preflight hears: small observers, each a listener on one link of the device layer.

An observer keeps what its device said during the listening window, in the form the checks
(:mod:`av4ev_cli.preflight.checks`) take it; it opens nothing and runs no thread (its link calls it).
Times are seconds since the window began (:meth:`begin`, with the links' clock, ``time.monotonic()``);
``stats`` is the link's :class:`~av4ev_cli.links.wire.WireStats` when it was closed.
"""

from __future__ import annotations

import datetime as dt
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.heading import Heading
from av4ev_cli.links.bno055_protocol import Motion
from av4ev_cli.links.can_monitor import BusCounter
from av4ev_cli.links.can_stats import BusStats, Snapshot
from av4ev_cli.links.mcs_protocol import Report
from av4ev_cli.links.wire import WireStats

NEUTRAL_SETTLE_S = 0.3  # cmmd echoes after this long from the first neutral command count
DARK, BRIGHT = 16, 240  # grey levels of clipped pixels


class Observer:
    """The window's start, and the link's statistics at the end."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()
        self.stats: WireStats | None = None

    def begin(self, t0: float) -> None:
        """The window starts at ``t0`` (s): what was heard before does not count."""
        self.t0 = t0

    @property
    def error(self) -> str | None:
        """The link's last failure (the port lost), or None."""
        return None if self.stats is None else self.stats.last_error


class McsObserver(Observer):
    """The MCS's reports: measured speeds (``info``) and, once the neutral commands have settled, the
    commands it echoes (``cmmd``: steer rad, speed m/s)."""

    def __init__(self) -> None:
        super().__init__()
        self.info_speeds: list[float] = []
        self.echoes: list[tuple[float, float]] = []
        self.neutral_from: float | None = None  # when the first neutral command went out (link clock, s)

    def __call__(self, t_s: float, rep: Report) -> None:
        if rep.kind == "info":
            self.info_speeds.append(rep.speed_mps)
        elif self.neutral_from is not None and t_s - self.neutral_from >= NEUTRAL_SETTLE_S:
            self.echoes.append((rep.steer_rad, rep.speed_mps))

    @property
    def bytes_in(self) -> int:
        return 0 if self.stats is None else self.stats.counts.get("bytes_in", 0)

    @property
    def good_frames(self) -> int:
        return 0 if self.stats is None else self.stats.frames


@dataclass
class GnssObs:
    """What the receiver said: per fix (s into the window, Fix), differential ages, dual-antenna headings,
    clock offsets (laptop - GNSS, s)."""

    fixes: list[tuple[float, Fix]] = field(default_factory=list)
    diff_ages_s: list[float] = field(default_factory=list)
    headings: int = 0
    clock_offsets_s: list[float] = field(default_factory=list)


def utc_seconds(utc: str | None) -> float | None:
    """UNIX seconds of a fix's ISO time with a date; None without a date."""
    if not utc or "T" not in utc:
        return None
    try:
        return dt.datetime.fromisoformat(utc.replace("Z", "+00:00")).timestamp()
    except ValueError:
        return None


class GnssObserver(Observer):
    """Fixes with a position, their differential age and UTC, and the headings (dual antenna, gpsd ATT)."""

    def __init__(self) -> None:
        super().__init__()
        self.obs = GnssObs()

    def begin(self, t0: float) -> None:
        """Forget what was heard so far and count from ``t0`` (the corrections have just begun to flow)."""
        self.obs = GnssObs()
        super().begin(t0)

    def __call__(self, t_s: float, item: Any) -> None:
        obs = self.obs
        if isinstance(item, Heading):
            obs.headings += 1
        elif isinstance(item, Fix) and item.lat_deg is not None:
            obs.fixes.append((t_s - self.t0, item))
            if item.diff_age_s is not None:
                obs.diff_ages_s.append(item.diff_age_s)
            utc = utc_seconds(item.utc)
            if utc is not None:
                obs.clock_offsets_s.append(time.time() - utc)


class ImuObserver(Observer):
    """The BNO055's yaw rates (rad/s) and its calibration status when the window closed."""

    def __init__(self, mode_ok: bool) -> None:
        super().__init__()
        self.mode_ok = mode_ok
        self.rates: list[float] = []
        self.calibration: tuple[int, int, int, int] | None = None

    def __call__(self, t_s: float, motion: Motion) -> None:
        self.rates.append(motion.yaw_rate_radps)


class FrameObserver(Observer):
    """Per camera frame: when it came, whether it differs from the one before (a frozen camera repeats
    itself), and the share of its pixels under- and over-exposed; the last frame for one perceive."""

    def __init__(self) -> None:
        super().__init__()
        self.times: list[float] = []
        self.new_frames = 0
        self.dark: list[float] = []
        self.bright: list[float] = []
        self._last: np.ndarray | None = None
        self.last_frame: np.ndarray | None = None

    def __call__(self, t_s: float, frame: np.ndarray) -> None:
        import cv2

        self.times.append(t_s - self.t0)
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
        small = grey[::4, ::4]
        if self._last is None or not np.array_equal(small, self._last):
            self.new_frames += 1
        self._last = small
        self.last_frame = frame
        self.dark.append(float(np.mean(small <= DARK)))
        self.bright.append(float(np.mean(small >= BRIGHT)))


class CanObserver(Observer):
    """The CAN monitor's own counting (:class:`~av4ev_cli.links.can_monitor.BusCounter`) over the window;
    ``snapshot`` when it closed."""

    def __init__(self, dbc: Any, bitrate: int, interface: str) -> None:
        super().__init__()
        self.dbc, self.interface = dbc, interface
        self.counter = BusCounter(BusStats(dbc, bitrate, start_time=time.time()))
        self.snapshot: Snapshot | None = None

    @property
    def error(self) -> str | None:
        """The interface failing again and again (the monitor would stop), or None."""
        return self.counter.failure

    def close(self) -> None:
        self.snapshot = self.counter.stats.snapshot(time.time())
