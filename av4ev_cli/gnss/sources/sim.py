"""The simulated RTK receiver (:mod:`av4ev_cli.gnss.receiver_model`) driving a track, through the NMEA parser."""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

from av4ev_cli.gnss.sources.base import Item, Source, sleep_ticks

if TYPE_CHECKING:
    from av4ev_cli.gnss.nmea import NmeaStreamParser
    from av4ev_cli.track import Track


def simulator(track: Track, parser: NmeaStreamParser | None = None, realtime: bool = False,
              name: str | None = None) -> Source:
    """One simulated lap of ``track`` (which needs an origin); ``realtime`` paces it at 10 Hz."""
    from av4ev_cli.gnss.receiver_model import SIM_START, simulate

    start = dt.datetime.now(dt.UTC) if realtime else SIM_START
    track.require_origin("the simulated receiver")
    from av4ev_cli.gnss.nmea import NmeaStreamParser  # pynmea2 when a source opens

    nmea = parser if parser is not None else NmeaStreamParser()

    def gen() -> Iterator[Item]:
        t0 = time.monotonic()
        for t, data in simulate(track, start=start):
            if realtime:
                yield from sleep_ticks(t - (time.monotonic() - t0))
            yield from nmea.feed(data)
            if realtime:  # a live receiver's line goes quiet between epochs
                yield from nmea.flush()
        yield from nmea.flush()

    return Source(f"sim {name or track.name}", gen(), nmea)
