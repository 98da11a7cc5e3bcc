"""The camera's checks, from what the frame observer heard: rate, age of the last frame, over- and under-exposure.

A frozen camera (identical frames) reads as a rate of new frames near 0; a dark one as
under-exposed. One ``perceive`` of the last frame (the calibration's grass threshold and BEV)
must see grass on both sides within a plausible distance: a wrong calibration or tau shows there.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from av4ev_cli.preflight.checks import Check, Status, skip
from av4ev_cli.preflight.observers import FrameObserver

MIN_FPS = 20.0
MAX_AGE_S = 0.3  # the drive's camera watchdog
EXPOSED_WARN, EXPOSED_FAIL = 0.10, 0.30  # fraction of pixels clipped
GRASS_MIN_M, GRASS_MAX_M = 1.0, 10.0  # nearest grass on each side, plausible on a kart track


def perceive_check(frame: Any, cal: Any, required: bool) -> Check:
    """One frame through the perception pipeline: the nearest grass left and right of the heading."""
    from av4ev_cli.perception.pipeline import Perception
    from av4ev_cli.perception.scan import HIT

    lim = f"grass both sides, nearest {GRASS_MIN_M:g}-{GRASS_MAX_M:g} m"
    fail: Status = "FAIL" if required else "WARN"
    if cal is None:
        return Check("camera perceive", "SKIP", "no calibration", lim)
    if frame is None:
        return Check("camera perceive", fail, "no frame", lim, "the camera sent no frame to look at")
    from av4ev_cli.errors import Av4evError

    try:
        scan = Perception(cal, frame.shape[1], frame.shape[0])(frame)
    except Av4evError as exc:  # a frame size the calibration was not made for
        return Check("camera perceive", fail, "cannot perceive", lim,
                     f"{exc}: is --calibration this camera's, at this resolution?")
    hit = scan.status == HIT
    near = {}
    for side, sel in (("left", scan.angles_rad > 0), ("right", scan.angles_rad < 0)):
        r = scan.ranges_m[hit & sel]
        near[side] = float(r.min()) if r.size else None
    value = ", ".join(f"{k} {'none' if v is None else f'{v:.1f} m'}" for k, v in near.items())
    if near["left"] is None and near["right"] is None:
        return Check("camera perceive", fail, value, lim, "no grass seen at all: tau is too high for this light or "
                     "the calibration is wrong: run tune-grass (and calibrate-bev) again")
    if any(v is not None and v < GRASS_MIN_M for v in near.values()):
        return Check("camera perceive", fail, value, lim, "grass right in front of the kart: tau too low (the "
                     "asphalt reads as grass) or a wrong calibration; is the kart on the track? run tune-grass")
    if any(v is None or v > GRASS_MAX_M for v in near.values()):
        return Check("camera perceive", "WARN", value, lim, "grass seen on one side only: is the kart straight on "
                     "the track? Otherwise check tau with tune-grass")
    return Check("camera perceive", "PASS", value, lim)


def camera_checks(c: FrameObserver | None, duration_s: float, required: bool, cal: Any = None) -> list[Check]:
    if c is None:
        return [skip("camera", "no --camera", required, "give --camera (a device index, a URL or a video file)")]
    fail: Status = "FAIL" if required else "WARN"
    rate = c.new_frames / duration_s
    ok = rate >= MIN_FPS
    out = [Check("camera rate", "PASS" if ok else fail, f"{rate:.1f} new frames/s", f"≥ {MIN_FPS:g}",
                 "" if ok else "the camera sends few or identical frames (frozen): check its USB cable and "
                               "restart it")]
    age = duration_s - c.times[-1] if c.times else float("inf")
    ok = age <= MAX_AGE_S
    out.append(Check("camera age", "PASS" if ok else fail, f"{age:.2f} s" if c.times else "no frame",
                     f"≤ {MAX_AGE_S:g} s", "" if ok else "no recent frame: the camera stopped sending"))
    if c.dark:
        dark, bright = float(np.mean(c.dark)), float(np.mean(c.bright))
        worst = max(dark, bright)
        st: Status = "FAIL" if worst > EXPOSED_FAIL else "WARN" if worst > EXPOSED_WARN else "PASS"
        out.append(Check("camera exposure", st if st != "FAIL" else fail,
                         f"{dark:.0%} dark, {bright:.0%} bright", f"≤ {EXPOSED_WARN:.0%} clipped",
                         "" if st == "PASS" else "set the exposure (auto-exposure on, or longer/shorter), clean the "
                                                 "lens; then tune-grass again"))
    out.append(perceive_check(c.last_frame, cal, required))
    return out
