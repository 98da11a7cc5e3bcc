"""A ROS 2 bag written by av4ev: one MCAP file as rosbag2 writes it, so ``ros2 bag play FILE.mcap`` takes it.

``ros2`` profile; one ``ros2msg`` schema per type with its full definition (every dependency after a
separator line, as rosbag2 stores it); CDR messages only (one serialization format in the file); each
channel with ``offered_qos_profiles`` metadata (a reliable, volatile publisher; ``/tf_static`` transient
local, as tf2's static broadcaster). The file is a :class:`~av4ev_cli.log.log_file.LogFile`: an old file of
that name is replaced only once the new one is whole, and a failed write is one line.

:class:`Ros2Bag` takes built messages (:mod:`av4ev_cli.log.ros2_messages`); :class:`Ros2RunLog` is the
drive's second sink (``drive --log-ros2``): it takes what :class:`~av4ev_cli.log.run_log.RunLog` takes,
call for call, and writes what ``log export --ros2`` makes of that run's Foxglove log.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, cast

import numpy as np

from av4ev_cli.errors import WorkFailed
from av4ev_cli.log import ros2_messages as rm
from av4ev_cli.log.log_file import LogFile

_QOS = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: {durability}\n"
        "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
        "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  avoid_ros_namespace_conventions: false\n")
VOLATILE, TRANSIENT_LOCAL = 2, 1


def qos_yaml(topic: str) -> str:
    """The ``offered_qos_profiles`` of a channel, in rosbag2's YAML (durations: "infinite")."""
    return _QOS.format(durability=TRANSIENT_LOCAL if topic == rm.TF_STATIC_TOPIC else VOLATILE)


class Ros2Bag:
    """An open ROS 2 MCAP file; :meth:`write` a message, :meth:`close` to finish it (or :meth:`discard`)."""

    def __init__(self, path: Path | str, metadata: dict[str, str] | None = None) -> None:
        from mcap.writer import CompressionType, Writer

        from av4ev_cli import __version__

        self.path = Path(path)
        self.file = LogFile(self.path)
        self.writer = Writer(cast(IO[Any], self.file), chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        self.writer.start(profile="ros2", library=f"av4ev {__version__}")
        if metadata:
            self.writer.add_metadata("av4ev", {k: str(v) for k, v in metadata.items()})
        self.channels: dict[str, tuple[int, str]] = {}
        self.schemas: dict[str, int] = {}
        self.counts: Counter[str] = Counter()
        self.closed = False

    def _channel(self, topic: str, msgtype: str) -> int:
        from av4ev_cli.log.ros2_types import definition

        have = self.channels.get(topic)
        if have is not None:
            assert have[1] == msgtype, f"{topic} is {have[1]}, not {msgtype}"
            return have[0]
        sid = self.schemas.get(msgtype)
        if sid is None:
            sid = self.schemas[msgtype] = self.writer.register_schema(msgtype, "ros2msg",
                                                                      definition(msgtype).encode())
        cid = self.writer.register_channel(topic, "cdr", sid, metadata={"offered_qos_profiles": qos_yaml(topic)})
        self.channels[topic] = (cid, msgtype)
        return cid

    def write(self, topic: str, msgtype: str, log_time_ns: int, message: Any) -> None:
        """One message (a rosbags dataclass of ``msgtype``) at ``log_time_ns`` (ns since the Unix epoch)."""
        from av4ev_cli.log.ros2_types import serialize

        cid = self._channel(topic, msgtype)
        self.writer.add_message(cid, log_time=int(log_time_ns), data=serialize(message, msgtype),
                                publish_time=int(log_time_ns), sequence=self.counts[topic])
        self.counts[topic] += 1

    def check(self) -> None:
        """WorkFailed (one line) once a write has failed."""
        self.file.check()

    def close(self) -> None:
        """Finish the file (summary, index) and put it in place; WorkFailed if that fails."""
        if self.closed:
            return
        self.closed = True
        try:
            self.writer.finish()
        except Exception as exc:  # noqa: BLE001 - mcap and OS errors
            self.file.check()
            raise WorkFailed(f"could not finish the ROS 2 bag {self.path}: {exc}") from None
        self.file.finish()

    def discard(self) -> None:
        """Give up: remove what was written (an old file of that name is left as it was)."""
        self.closed = True
        self.file.discard()


class Ros2RunLog:
    """``drive --log-ros2``: RunLog's calls (``t_s``: the loop's seconds, log time ``t0_ns`` + t_s) written as
    the ROS 2 messages ``log export --ros2`` makes of the Foxglove log (:mod:`av4ev_cli.log.ros2_export`)."""

    def __init__(self, path: Path | str, t0_ns: int, metadata: dict[str, str] | None = None) -> None:
        self.bag = Ros2Bag(path, {**(metadata or {}), "t0_ns": str(t0_ns)})
        self.t0_ns = int(t0_ns)
        self.path = self.bag.path
        self._scan_frame_sent = False

    def ns(self, t_s: float) -> int:
        return self.t0_ns + int(round(t_s * 1e9))

    def gnss(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float, sigma_m: float) -> None:
        var = sigma_m * sigma_m if math.isfinite(sigma_m) else 0.0
        n = self.ns(t_s)
        self.bag.write(rm.GNSS_TOPIC, rm.NAVSATFIX, n, rm.navsatfix(n, "gnss", lat_deg, lon_deg, alt_m,
                                                                    [var, 0, 0, 0, var, 0, 0, 0, 4 * var], 2))

    def pose(self, t_s: float, x_m: float, y_m: float, yaw_rad: float) -> None:
        n, q = self.ns(t_s), rm.yaw_quat(yaw_rad)
        write_pose(self.bag, n, n, "map", (x_m, y_m, 0.0), q)
        write_tf(self.bag, n, n, "map", rm.BASE_FRAME, (x_m, y_m, 0.0), q)

    def scan(self, t_s: float, angles_rad: np.ndarray, ranges_m: np.ndarray, offset_xy_m: tuple[float, float]) -> None:
        n = self.ns(t_s)
        self._scan_frame_sent = write_scan(self.bag, n, n, float(angles_rad[0]), float(angles_rad[-1]), ranges_m,
                                           (offset_xy_m[0], offset_xy_m[1], 0.0), self._scan_frame_sent)

    def image(self, t_s: float, jpeg: bytes) -> None:
        """The JPEG RunLog.image logged (encoded once, there), as a CompressedImage."""
        n = self.ns(t_s)
        self.bag.write(rm.IMAGE_TOPIC, rm.COMPRESSED_IMAGE, n, rm.compressed_image(n, "camera", "jpeg", jpeg))

    def raw_image(self, t_s: float, bgr: np.ndarray, received_s: float | None = None) -> None:
        h, w = bgr.shape[:2]
        self.bag.write(rm.RAW_IMAGE_TOPIC, rm.IMAGE, self.ns(t_s if received_s is None else received_s),
                       rm.image(self.ns(t_s), "camera", w, h, "bgr8", 3 * w, np.ascontiguousarray(bgr).tobytes()))

    def record(self, topic: str, t_s: float, payload: dict[str, Any]) -> None:
        """A JSON channel's message: those with a standard type are written, the others are not."""
        from av4ev_cli.jsonsafe import finite_json

        n = self.ns(t_s)
        write_json(self.bag, topic, n, finite_json({"t_s": round(t_s, 6), **payload}))

    def check(self) -> None:
        self.bag.check()

    def close(self) -> None:
        self.bag.close()

    def discard(self) -> None:
        self.bag.discard()


# --- what both the export and the live sink write ---------------------------------------------------------------
def write_pose(bag: Ros2Bag, log_ns: int, stamp_ns: int, frame: str, xyz: Sequence[float], q: Sequence[float]) -> None:
    bag.write(rm.POSE_TOPIC, rm.ODOMETRY, log_ns, rm.odometry(stamp_ns, frame, xyz, q))


def write_tf(bag: Ros2Bag, log_ns: int, stamp_ns: int, parent: str, child: str, xyz: Sequence[float],
             q: Sequence[float]) -> None:
    bag.write(rm.TF_TOPIC, rm.TF, log_ns, rm.tf(stamp_ns, parent, child, xyz, q))


def write_scan(bag: Ros2Bag, log_ns: int, stamp_ns: int, start_rad: float, end_rad: float, ranges_m: Any,
               offset_xyz_m: Sequence[float], frame_sent: bool) -> bool:
    """The scan, after (the first time) its frame on ``/tf_static``; returns True (the frame is sent)."""
    if not frame_sent:
        bag.write(rm.TF_STATIC_TOPIC, rm.TF, log_ns, rm.tf(stamp_ns, rm.BASE_FRAME, rm.SCAN_FRAME, offset_xyz_m,
                                                           (0.0, 0.0, 0.0, 1.0)))
    bag.write(rm.SCAN_TOPIC, rm.LASER_SCAN, log_ns, rm.laser_scan(stamp_ns, start_rad, end_rad, ranges_m))
    return True


JSON_TOPICS = {"/drive/command": (rm.COMMAND_TOPIC, rm.ACKERMANN), "/mcs/feedback": (rm.FEEDBACK_TOPIC, rm.ACKERMANN),
               "/drive/watchdog": (rm.DIAGNOSTICS_TOPIC, rm.DIAGNOSTICS), "/raw/imu": (rm.IMU_TOPIC, rm.IMU)}


def _num(payload: dict[str, Any], key: str) -> float:
    v = payload.get(key)
    return float(v) if isinstance(v, (int, float)) else math.nan


def write_json(bag: Ros2Bag, topic: str, log_ns: int, payload: dict[str, Any]) -> bool:
    """A message of one of the drive log's JSON channels, if a standard type holds it (:data:`JSON_TOPICS`);
    False for the others (timing, simulator truth, NTRIP events, the raw GNSS in local metres)."""
    target = JSON_TOPICS.get(topic)
    if target is None:
        return False
    out_topic, msgtype = target
    if msgtype == rm.ACKERMANN:
        msg = rm.ackermann(log_ns, _num(payload, "steer_deg"), _num(payload, "speed_mps"))
    elif msgtype == rm.IMU:
        msg = rm.imu(log_ns, _num(payload, "yaw_rad"), _num(payload, "yaw_rate_radps"))
    else:
        msg = rm.diagnostics(log_ns, payload)
    bag.write(out_topic, msgtype, log_ns, msg)
    return True
