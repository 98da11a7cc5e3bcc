"""``--backend kart``: the real kart (or ``av4ev emulate``) -- the MCS over its serial link and a camera.

* MCS: the 25-byte command goes out over pyserial (:mod:`av4ev_cli.links.mcs_serial`); a reader
  thread decodes the 35-byte reports and hands on the ``info`` ones (measured speed and steer) as
  MCS feedback, timestamped when they arrive.
* Camera: ``cv2.VideoCapture`` (a device index, a URL or a file) read in a grab thread that stamps
  each frame when it is grabbed, so the watchdog sees real ages. A file is played at its own rate.
* Nothing is written to the MCS until :meth:`KartBackend.arm`; :meth:`close` stops the threads and
  closes the port (the loop has already sent its stop commands).

* Pose (pursuit): GNSS, dual-antenna heading and the BNO055 through :mod:`av4ev_cli.drive.kart_pose`;
  the watchdog then also needs a fresh heading (``extra_needs``).

Times are seconds since :meth:`start`, wall clock.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from typing import Any

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.kart_pose import PoseConfig, PoseSensors
from av4ev_cli.drive.samples import CameraFrame, McsFeedback, Sample
from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.links import mcs_serial

LOST_AFTER = 5  # reads or writes failing in a row: the MCS's port is gone (unplugged, the emulator ended)
MCS_SILENT_END_S = 3.0  # armed, and no info report for this long: the run ends (the watchdog stopped it at 0.5 s)


class McsLink:
    """The laptop end of the MCS serial link."""

    def __init__(self, device: str, on_report: Any, baud: int = mcs_serial.BAUD) -> None:
        from av4ev_cli.serial_port import open_serial

        self.port = open_serial(device, baud, "mcs_port")
        self.decoder = mcs_serial.ReportDecoder()
        self._on_report = on_report
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="mcs-reader", daemon=True)
        self.sent = 0
        self.write_errors = 0
        self._failures_in_row = 0
        self.lost: str | None = None  # why the port is gone (LOST_AFTER failures in a row), else None

    def start(self) -> None:
        with contextlib.suppress(Exception):  # reports queued during the preflight and the ARM prompt are old
            self.port.reset_input_buffer()
        self._thread.start()

    def _failed(self, exc: Exception) -> None:
        self._failures_in_row += 1
        if self._failures_in_row >= LOST_AFTER and self.lost is None:
            self.lost = f"{type(exc).__name__}: {exc}"

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.port.read(256)
            except Exception as exc:  # the port went away: the watchdog sees the feedback go stale
                self._failed(exc)
                time.sleep(0.05)
                continue
            if data:
                self._failures_in_row = 0
                for rep in self.decoder.feed(data):
                    self._on_report(rep)

    def write(self, steer_deg: float, speed_mps: float) -> None:
        steer = max(-mcs_serial.MAX_ABS_STEER_DEG, min(mcs_serial.MAX_ABS_STEER_DEG, steer_deg))
        try:
            self.port.write(mcs_serial.encode_command(steer, speed_mps))
            self.sent += 1
        except Exception as exc:
            self.write_errors += 1
            self._failed(exc)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
        with contextlib.suppress(Exception):
            self.port.flush()
        self.port.close()


class CameraGrab:
    """A grab thread over ``cv2.VideoCapture``; keeps the newest frame with its grab time."""

    def __init__(self, source: str, clock: Any) -> None:
        import cv2

        src: int | str = int(source) if source.isdigit() else source
        self.cap = cv2.VideoCapture(src)
        if not self.cap.isOpened():
            raise InputError("cannot open the camera (a device index, a URL or a video file)", "camera")
        fps = self.cap.get(cv2.CAP_PROP_FPS)
        self.width = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.is_file = isinstance(src, str) and "://" not in src
        self.period_s = 1.0 / fps if self.is_file and fps and fps > 0 else 0.0
        self._clock = clock
        self.latest: CameraFrame | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._grab, name="camera-grab", daemon=True)
        self.frames = 0

    def start(self) -> None:
        self._thread.start()

    def _grab(self) -> None:
        next_t = self._clock()
        while not self._stop.is_set():
            if self.period_s:
                wait = next_t - self._clock()
                if wait > 0:
                    time.sleep(wait)
                next_t += self.period_s
            ok, frame = self.cap.read()
            if not ok:
                if self.is_file:
                    return  # end of the file: frames stop, the watchdog stops the kart
                time.sleep(0.01)
                continue
            with self._lock:
                self.latest = CameraFrame(self._clock(), frame)
                self.frames += 1

    def take(self) -> CameraFrame | None:
        with self._lock:
            f, self.latest = self.latest, None
        return f

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)
        self.cap.release()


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
        self.camera: CameraGrab | None = None
        self.mcs = McsLink(mcs_port, self._on_report)
        try:
            self.camera = CameraGrab(camera, self.clock) if camera is not None else None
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

    def _on_report(self, rep: mcs_serial.Report) -> None:
        if rep.kind == "info":
            self._feedback.append(McsFeedback(self.clock(), rep.speed_mps, math.degrees(rep.steer_rad)))

    def start(self) -> None:
        self._t0 = time.monotonic()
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
        if self.camera is not None:
            f = self.camera.take()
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
