"""``--backend replay``: a log recorded with ``--log-raw`` fed back through the loop, open loop (or a ROS 2
recording of the original stack's sensors: :mod:`av4ev_cli.drive.replay_ros2`).

The samples (``/raw/imu``, ``/raw/gnss``, ``/mcs/feedback``, ``/camera/image/raw``) come back in the
order and with the timestamps they had, so localisation, perception and the controllers recompute
exactly what they did; the commands go nowhere (they are only logged). There is no ground truth:
the metrics use the EKF pose.

The log is read through :mod:`av4ev_cli.log.mcap_read`: one cut short (the laptop lost power,
``kill -9``: no summary, the last chunk torn) replays up to the cut (:attr:`RawLog.warning` says
so); a file that is not such a log is one InputError.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.drive_config import DriveConfig, migrate_recorded
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback, Sample
from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin
from av4ev_cli.log.run_log import RAW_IMAGE_TOPIC

_ORDER = {CameraFrame: 0, GnssFix: 1, ImuSample: 2, McsFeedback: 3}  # the simulator's tie order
RAW_INPUT_TOPICS = ("/raw/imu", "/raw/gnss", "/mcs/feedback", RAW_IMAGE_TOPIC)
NOT_A_DRIVE_LOG = "not a log of av4ev drive (no av4ev metadata)"


def _damage(error: str) -> str:
    """The reader's note on where a file stops, in words (a torn record is the usual cut)."""
    if error.startswith("EndOfFile") or "unpack requires a buffer" in error:
        return "it ends in the middle of a record"
    return error


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) else math.nan


@dataclass
class RawLog:
    """A ``--log-raw`` log read back: (time the loop got it, sample) in that order, the ``av4ev``
    metadata, and ``cut``: why reading stopped early (a log cut short by a power loss or
    ``kill -9``), None when it was read to its end."""

    samples: list[tuple[float, Sample]]
    meta: dict[str, str]
    where: str
    cut: str | None = None
    damaged_inside: bool = False  # a closed log (with its summary) that has a bad chunk: read up to it

    @property
    def warning(self) -> str | None:
        """One line for the operator when the log was cut short (or damaged), else None."""
        if self.cut is None:
            return None
        end = self.samples[-1][0] if self.samples else 0.0
        what, where = ("damaged", "the damage") if self.damaged_inside else ("cut short", "the cut")
        return f"{self.where}: the log is {what} ({_damage(self.cut)}); replaying its first {end:.1f} s, up to {where}"


def load_raw_log(path: Path | str, origin: Origin | None = None, topics: dict[str, str] | None = None) -> RawLog:
    """A ``--log-raw`` log, read through :mod:`av4ev_cli.log.mcap_read`; or a ROS 2 recording (rosbag2 folder,
    ``.db3``, ROS 2 MCAP), its fixes put in the local frame about ``origin`` (the track's), ``topics`` the
    ``--topic`` overrides of its roles (InputError ``--topic`` for an av4ev log, whose topics are fixed).

    A camera frame carries its capture time and reached the loop later (its log time); every other
    sample reached the loop at its own time. A log cut short is read up to the damage (``cut``).
    InputError if the file is not such a log (not MCAP, empty, garbage, no av4ev metadata, no raw
    inputs before the cut).
    """
    from av4ev_cli.log.mcap_read import Decoders, Tail, messages, metadata_of, one_line, open_log

    where = str(path)
    from av4ev_cli.drive.replay_ros2 import is_ros2

    if is_ros2(Path(path)):
        return _load_ros2(Path(path), origin, topics or {})
    if topics:
        raise InputError("goes with a ROS 2 recording; an av4ev --log-raw log's topics are fixed", "--topic")
    out: list[tuple[float, Sample]] = []
    tail = Tail()
    with open_log(path, where, not_mcap="not an MCAP file (bad magic); expected a log of av4ev drive --log-raw") as f:
        meta_tail = Tail()
        meta = metadata_of(f, "av4ev", meta_tail)
        if meta is None or "t0_ns" not in meta:
            if meta is None and meta_tail.error is not None:
                raise InputError(f"not a readable MCAP log ({_damage(meta_tail.error)}); expected a log of av4ev drive "
                                 "--log-raw", where)
            raise InputError(NOT_A_DRIVE_LOG, where)
        dec = Decoders()
        try:
            t0 = int(meta["t0_ns"])
            for schema, ch, msg in messages(f, topics=RAW_INPUT_TOPICS, tail=tail, validate_crcs=True):
                d = dec.decode(schema, ch, msg.data)
                smp: Sample
                if ch.topic == RAW_IMAGE_TOPIC:
                    a = np.frombuffer(d.data, np.uint8).reshape(d.height, d.step)[:, : 3 * d.width]
                    stamp = d.timestamp.seconds * 1_000_000_000 + d.timestamp.nanos
                    out.append(((msg.log_time - t0) / 1e9,
                                CameraFrame((stamp - t0) / 1e9, a.reshape(d.height, d.width, 3).copy())))
                    continue
                t = float(d["t_s"])
                if ch.topic == "/raw/imu":
                    smp = ImuSample(t, _num(d.get("yaw_rad")), _num(d.get("yaw_rate_radps")))
                elif ch.topic == "/raw/gnss":
                    smp = GnssFix(t, _num(d.get("x_m")), _num(d.get("y_m")), _num(d.get("sigma_m")),
                                  str(d.get("quality", "gps")))
                else:
                    smp = McsFeedback(t, _num(d.get("speed_mps")), _num(d.get("steer_deg")))
                out.append((t, smp))
        except Exception as exc:  # noqa: BLE001 - protobuf, JSON, key and shape errors of a bad message
            raise InputError(f"cannot read the log: {one_line(exc)}", where) from None
    if not any(isinstance(s, (ImuSample, GnssFix)) for _, s in out):
        if tail.error is not None:
            raise InputError(f"the log is cut short before its first raw input ({_damage(tail.error)})", where)
        raise InputError("the log has no raw inputs; record it with av4ev drive --log-raw", where)
    out.sort(key=lambda ts: (ts[0], _ORDER[type(ts[1])]))
    return RawLog(out, meta, where, tail.error, tail.indexed and tail.error is not None)


def _load_ros2(path: Path, origin: Origin | None, topics: dict[str, str]) -> RawLog:
    from av4ev_cli.drive.replay_ros2 import load_ros2_recording
    from av4ev_cli.log.recording import open_recording

    with open_recording(path, str(path)) as rec:
        samples, meta = load_ros2_recording(rec, origin, topics)
    samples.sort(key=lambda ts: (ts[0], _ORDER[type(ts[1])]))
    return RawLog(samples, meta, str(path))


def frame_size(raw: RawLog) -> tuple[int, int] | None:
    """(width, height) px of the log's first camera frame (a ROS 2 recording's camera has its own size), None
    without frames."""
    for _, sample in raw.samples:
        if isinstance(sample, CameraFrame):
            h, w = sample.image.shape[:2]
            return int(w), int(h)
    return None


MODE_INPUTS: dict[str, tuple[tuple[type, str], ...]] = {  # what a mode cannot replay without
    "pursuit": ((GnssFix, "GNSS fixes (/raw/gnss)"), (ImuSample, "IMU samples (/raw/imu)")),
    "reactive": ((CameraFrame, f"camera frames ({RAW_IMAGE_TOPIC})"),),
}


def check_replay_mode(raw: RawLog, mode: str) -> None:
    """InputError (one line) when the log lacks an input ``mode`` needs: reactive on a pursuit log (no camera
    frames) would never move. The recorded mode (metadata ``mode``) is named; another mode whose inputs are
    all there replays."""
    recorded = raw.meta.get("mode", "")
    for kind, what in MODE_INPUTS.get(mode, ()):
        if not any(isinstance(sample, kind) for _, sample in raw.samples):
            was = f"a {recorded} log" if recorded else "the log"
            again = f"; replay it with --mode {recorded}" if recorded and recorded != mode else ""
            raise InputError(f"{was} with no {what}: --mode {mode} cannot replay it{again}", raw.where)


def read_raw_log(path: Path) -> tuple[list[tuple[float, Sample]], dict[str, str]]:
    """(samples, metadata) of :func:`load_raw_log`: the older entry point, which drops ``cut`` (a caller
    that warns about a log cut short uses :func:`load_raw_log`)."""
    raw = load_raw_log(path)
    return raw.samples, raw.meta


class ReplayBackend(Backend):
    """Hands the recorded samples to the loop tick by tick (a :class:`av4ev_cli.drive.backend.Backend`);
    ``send`` only counts. There is no ground truth; the run ends with the log (``end_s``)."""

    name = "replay"
    has_ground_truth = False
    needs: tuple[str, ...] = ()
    armed = True

    def __init__(self, samples: list[tuple[float, Sample]]) -> None:
        self.samples = samples
        self.i = 0
        self.sent = 0
        self.end_s: float | None = samples[-1][0] if samples else 0.0

    def advance(self, t_s: float) -> list[Sample]:
        j = self.i
        n = len(self.samples)
        while j < n and self.samples[j][0] <= t_s + 1e-9:
            j += 1
        out, self.i = [s for _, s in self.samples[self.i:j]], j
        return out

    def send(self, steer_deg: float, speed_mps: float) -> None:
        self.sent += 1

    def stop(self, steer_deg: float) -> None:
        self.send(steer_deg, 0.0)

    def disarm(self) -> None:
        pass

    def truth(self) -> None:
        return None

    def close(self) -> None:
        pass


def recorded_config(meta: dict[str, str]) -> DriveConfig | None:
    """The drive config a log was recorded with (its metadata), or None. A log from before a key moved
    (``sim.camera_fps`` is ``camera.rate_hz`` now) replays as it was: its config is migrated, silently."""
    from av4ev_cli.config import validate

    text = meta.get("config_json")
    if not text:
        return None
    return validate(DriveConfig, migrate_recorded(json.loads(text)), "config_json")
