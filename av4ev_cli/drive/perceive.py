"""Stage 2c of a tick (reactive), perceive: the paper's boundary detection on the tick's new camera frame.

The perception pipeline (:class:`av4ev_cli.perception.pipeline.Perception`: grass mask, bird's-eye view,
the 361-ray scan over [-pi/2, pi/2], angles counter-clockwise from the heading) runs once per new frame;
a tick without one has no scan.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from av4ev_cli.drive.samples import CameraFrame


@dataclass(slots=True)
class Perceived:
    """The frame and its scan (``ranges_m``, ``angles_rad``: a :class:`av4ev_cli.perception.scan.ScanResult`)."""

    frame: CameraFrame
    scan: Any


class Perceive:
    """``perception``: the pipeline (a callable image -> scan with a ``cal``), None in pursuit (nothing to see)."""

    def __init__(self, perception: Callable[[np.ndarray], Any] | None) -> None:
        self.perception = perception

    @property
    def reference_offset_m(self) -> tuple[float, float]:
        """Where the scan's rays start, from the rear-axle centre (vehicle frame, m): the calibration's."""
        assert self.perception is not None
        return self.perception.cal.reference_offset_m  # type: ignore[attr-defined]

    def __call__(self, frame: CameraFrame | None) -> Perceived | None:
        if frame is None or self.perception is None:
            return None
        return Perceived(frame, self.perception(frame.image))
