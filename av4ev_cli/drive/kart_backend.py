"""``--backend kart``: the real kart (or ``av4ev emulate``) -- the MCS over its serial link and a camera.

Every device is read through the device layer (:mod:`av4ev_cli.links`):

* MCS (:class:`~av4ev_cli.links.mcs_link.McsLink`): the 25-byte command goes out from the loop;
  the link's thread decodes the 35-byte reports, and the ``info`` ones (measured speed and steer)
  become MCS feedback, stamped when they arrive.
* Camera (:class:`~av4ev_cli.links.camera_link.CameraLink`): each frame stamped when it is grabbed,
  so the watchdog sees real ages; the loop takes the newest one. A file is played at its own rate.
* Nothing is written to the MCS until :meth:`KartBackend.arm`; :meth:`close` stops the links and
  closes their ports (the loop has already sent its stops).

* Pose (pursuit): GNSS, dual-antenna heading and the BNO055 through :mod:`av4ev_cli.drive.kart_pose`;
  the watchdog then also needs a fresh heading (``needs``).

Times are seconds since :meth:`start`, wall clock.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque

import numpy as np

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.kart_pose import PoseConfig, PoseSensors
from av4ev_cli.drive.samples import CameraFrame, McsFeedback, Sample
from av4ev_cli.errors import WorkFailed
from av4ev_cli.links.camera_link import CameraLink
from av4ev_cli.links.mcs_link import LOST_AFTER, McsLink
from av4ev_cli.links.mcs_protocol import Report

__all__ = ["LOST_AFTER", "MCS_SILENT_END_S", "KartBackend"]

MCS_SILENT_END_S = 3.0  # armed, and no info report for this long: the run ends (the watchdog stopped it at 0.5 s)


class _NewestFrame:
    """A camera listener keeping only the newest frame, for the loop to take once a tick."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._frame: CameraFrame | None = None

    def __call__(self, t_s: float, image: np.ndarray) -> None:
        with self._lock:
            self._frame = CameraFrame(t_s, image)

    def take(self) -> CameraFrame | None:
        with self._lock:
            f, self._frame = self._frame, None
        return f


class KartBackend(Backend):
    """The loop's back end on the kart (a :class:`av4ev_cli.drive.backend.Backend`): ``advance`` waits for
    wall-clock time ``t``; ``send`` writes to the MCS once armed. No ground truth."""

    name = "kart"
    has_ground_truth = False
    end_s: float | None = None

    def __init__(self, mcs_port: str, camera: str | None, auto_rearm: bool = False,
                 pose: PoseConfig | None = None) -> None:
        self.auto_rearm = auto_rearm  # --arm: the emulator or the kart on stands; else the operator re-arms
        self._t0 = time.monotonic()
        self._feedback: deque[McsFeedback] = deque(maxlen=1000)
        self.pose: PoseSensors | None = None
        self.camera: CameraLink | None = None
        self._frames = _NewestFrame()
        self.mcs = McsLink(mcs_port, clock=self.clock)
        self.mcs.add_listener(self._on_report)
        try:
            if camera is not None:
                self.camera = CameraLink(camera, self.clock)
                self.camera.add_listener(self._frames)
            self.pose = PoseSensors(pose, self.clock) if pose is not None else None
        except BaseException:
            with contextlib.suppress(Exception):  # the opening error is the one to report
                self.close()
            raise
        self.needs: tuple[str, ...] = ("heading",) if pose is not None else ()
        self.armed = False
        self.ever_armed = False
        self.started = False
        self._last_feedback_t: float | None = None
        self._armed_t = 0.0

    def clock(self) -> float:
        return time.monotonic() - self._t0

    def _on_report(self, t_s: float, rep: Report) -> None:
        if rep.kind == "info":
            self._feedback.append(McsFeedback(t_s, rep.speed_mps, math.degrees(rep.steer_rad)))

    def start(self) -> None:
        self._t0 = time.monotonic()
        self.mcs.discard_input()  # reports queued during the preflight and the ARM prompt are old
        self.mcs.start()
        if self.camera is not None:
            self.camera.start()
        if self.pose is not None:
            self.pose.start()
        self.started = True

    def arm(self) -> None:
        if not self.ever_armed:
            self._armed_t = self.clock()
        self.armed = self.ever_armed = True

    def disarm(self) -> None:
        """After a safety stop: only stops go out until the operator arms again (unless auto_rearm)."""
        if not self.auto_rearm:
            self.armed = False

    def advance(self, t_s: float) -> list[Sample]:
        """The samples that arrived by wall-clock time ``t_s``. WorkFailed when the MCS link is gone
        (its port failing, or armed and silent for ``MCS_SILENT_END_S``): the loop then sends its
        stops, and the run ends with one line saying the kart may still be moving."""
        if not self.started:
            self.start()
        wait = t_s - self.clock()
        if wait > 0:
            time.sleep(wait)
        if self.mcs.lost is not None:
            raise WorkFailed(f"the MCS link is lost ({self.mcs.lost}): stops can no longer reach the kart, which "
                             "keeps its last command; use the remote kill switch")
        if self._feedback:
            self._last_feedback_t = self._feedback[-1].t_s
        silent = self.clock() - (self._last_feedback_t if self._last_feedback_t is not None else self._armed_t)
        if self.ever_armed and silent > MCS_SILENT_END_S:
            raise WorkFailed(f"no info report from the MCS for {silent:.1f} s: the link or the MCS is down and "
                             "stops may not reach the kart; use the remote kill switch")
        out: list[Sample] = []
        while self._feedback:
            out.append(self._feedback.popleft())
        f = self._frames.take()
        if f is not None:
            out.append(f)
        if self.pose is not None:
            out.extend(self.pose.take())
        out.sort(key=lambda s: s.t_s)
        return out

    def send(self, steer_deg: float, speed_mps: float) -> None:
        """Nothing before the first arming; once disarmed, only speed 0 (the steering as asked)."""
        if self.ever_armed:
            self.mcs.write(steer_deg, speed_mps if self.armed else 0.0)

    def stop(self, steer_deg: float) -> None:
        self.send(steer_deg, 0.0)

    def truth(self) -> None:
        return None

    def close(self) -> None:
        errors = []
        for part in (self.pose, self.camera, self.mcs):
            if part is None:
                continue
            try:
                part.close()
            except Exception as exc:
                errors.append(str(exc))
        if errors:
            raise WorkFailed("closing the kart link: " + "; ".join(errors))
