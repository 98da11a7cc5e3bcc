"""The camera: frames grabbed for the duration; rate, age of the last frame, over- and under-exposure.

A frozen camera (identical frames) reads as a rate of new frames near 0; a dark one as
under-exposed. (One ``perceive`` of a frame is not done here yet.)
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from av4ev_cli.preflight.checks import Check, Status, skip
from av4ev_cli.preflight.listen import _Thread

MIN_FPS = 20.0
MAX_AGE_S = 0.3  # the drive's camera watchdog
DARK, BRIGHT = 16, 240  # grey levels
EXPOSED_WARN, EXPOSED_FAIL = 0.10, 0.30  # fraction of pixels clipped


class CameraListener(_Thread):
    """A ``cv2.VideoCapture`` source (device index, URL or video file at its own rate)."""

    name = "preflight-camera"

    def __init__(self, source: str) -> None:
        import cv2

        from av4ev_cli.errors import InputError

        super().__init__()
        src: int | str = int(source) if source.isdigit() else source
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise InputError("cannot open the camera (a device index, a URL or a video file)", "camera")
        fps = self.cap.get(cv2.CAP_PROP_FPS)
        self.period_s = 1.0 / fps if isinstance(src, str) and "://" not in src and fps and fps > 0 else 0.0
        self.times: list[float] = []
        self.new_frames = 0
        self.dark: list[float] = []
        self.bright: list[float] = []
        self._last: Any = None

    def _run(self) -> None:
        import cv2

        while not self.stop.is_set():
            if self.period_s:
                time.sleep(self.period_s)
            ok, frame = self.cap.read()
            if not ok:
                if self.period_s:
                    return
                continue
            self.times.append(self.now())
            grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
            small = grey[::4, ::4]
            if self._last is None or not np.array_equal(small, self._last):
                self.new_frames += 1
            self._last = small
            self.dark.append(float(np.mean(small <= DARK)))
            self.bright.append(float(np.mean(small >= BRIGHT)))

    def close(self) -> None:
        self.cap.release()


def camera_checks(c: CameraListener | None, duration_s: float, required: bool) -> list[Check]:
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
    return out
