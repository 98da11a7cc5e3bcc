"""The camera: ``cv2.VideoCapture`` (a device index, a URL or a video file) read in the link's thread.

Each frame (BGR uint8, height x width x 3) is handed on stamped (the link's clock) when it was
grabbed, so the drive's watchdog sees real ages. A file, or a device path, is played at its own
frame rate on a fixed schedule (work done on the frames does not slow it) and ends at its end: the
frames stop, the watchdog stops the kart. A device that fails to give a frame is tried again
(``bad_frames`` counts those).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.links.wire import Wire

RETRY_S = 0.01  # after a failed grab from a live camera


class CameraLink(Wire[np.ndarray]):
    """Frames from ``source`` to the listeners; ``width``/``height`` as the capture reports them (0: unknown)."""

    name = "camera"

    def __init__(self, source: str, clock: Callable[[], float] = time.monotonic) -> None:
        import cv2

        super().__init__(clock)
        src: int | str = int(source) if source.isdigit() else source
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise InputError("cannot open the camera (a device index, a URL or a video file)", "camera")
        fps = self.cap.get(cv2.CAP_PROP_FPS)
        self.width = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.is_file = isinstance(src, str) and "://" not in src
        self.period_s = 1.0 / fps if self.is_file and fps and fps > 0 else 0.0
        self.ended = False  # a file played to its end

    def _run(self) -> None:
        next_t = self.clock()
        while not self.stopping:
            if self.period_s:
                wait = next_t - self.clock()
                if wait > 0 and self.wait(wait):
                    return
                next_t += self.period_s
            ok, frame = self.cap.read()
            if not ok:
                if self.is_file:
                    self.ended = True
                    return
                self._bad()
                self.wait(RETRY_S)
                continue
            self._publish(self.clock(), frame)

    def _release(self) -> None:
        self.cap.release()
