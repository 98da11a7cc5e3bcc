"""Stage 1 of a tick, ingest: the samples a backend handed over, sorted out for the stages after it.

The samples stay in their time order (the EKF takes them one by one). A camera frame counts once: a frame
no newer than the last one seen (the kart's grabber, a replay, may hand the same capture again) is
dropped; of the new frames the newest is the one perception sees this tick. Times are the loop's clock (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from av4ev_cli.drive.samples import CameraFrame, Sample


@dataclass(slots=True)
class Inputs:
    """One tick's input: ``samples`` in time order (frames already seen left out), ``frame`` the newest new
    camera frame (None: none this tick), ``seen`` the (sensor, capture time) pairs the watchdog counts as fresh."""

    samples: list[Sample]
    frame: CameraFrame | None = None
    seen: list[tuple[str, float]] = field(default_factory=list)


class Ingest:
    """Remembers the newest camera frame's capture time across ticks; call it with each tick's samples."""

    def __init__(self) -> None:
        self.last_frame_t_s = -math.inf

    def __call__(self, samples: list[Sample]) -> Inputs:
        kept: list[Sample] = []
        out = Inputs(kept)
        for sample in samples:
            if isinstance(sample, CameraFrame):
                if sample.t_s <= self.last_frame_t_s:
                    continue
                self.last_frame_t_s = sample.t_s
                out.frame = sample
                out.seen.append(("camera", sample.t_s))
            kept.append(sample)
        return out
