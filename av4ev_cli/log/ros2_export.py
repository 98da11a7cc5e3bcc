"""``av4ev log export RUN.mcap --ros2 -o RUN_ros2.mcap``: a drive log (Foxglove MCAP) as a ROS 2 bag.

Read through the one reader (:mod:`av4ev_cli.log.recording`), in log-time order; every message of a channel
with a standard ROS 2 type is converted (:mod:`av4ev_cli.log.ros2_messages`, the topics and types there) and
written with its source log time, and its header stamp is the source message's timestamp (the log time for the
JSON channels, which have none). The others (``/scene``, ``/drive/timing``, ``/sim/truth``, ``/ntrip/event``,
``/raw/gnss``, ``/lap``, ``/lap/delta``) are left out and listed. The input is never written; a log cut short is exported up to the
damage, and said so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.log import ros2_messages as rm
from av4ev_cli.log.ros2_bag import Ros2Bag, write_json, write_pose, write_scan, write_tf

PROTOBUF_TOPICS = {"foxglove.LocationFix": rm.GNSS_TOPIC, "foxglove.PoseInFrame": rm.POSE_TOPIC,
                   "foxglove.FrameTransform": rm.TF_TOPIC, "foxglove.LaserScan": rm.SCAN_TOPIC,
                   "foxglove.CompressedImage": rm.IMAGE_TOPIC, "foxglove.RawImage": rm.RAW_IMAGE_TOPIC}


def _stamp_ns(msg: Any, log_ns: int) -> int:
    """A Foxglove message's ``timestamp`` (ns), else the log time."""
    if hasattr(msg, "HasField") and msg.HasField("timestamp"):
        return int(msg.timestamp.seconds) * 1_000_000_000 + int(msg.timestamp.nanos)
    return log_ns


def _xyz(v: Any) -> tuple[float, float, float]:
    return float(v.x), float(v.y), float(v.z)


def _q(q: Any) -> tuple[float, float, float, float]:
    return float(q.x), float(q.y), float(q.z), float(q.w)


class _Converter:
    """Writes the ROS 2 message(s) of one source message; remembers the scan's frame was sent."""

    def __init__(self, bag: Ros2Bag) -> None:
        self.bag = bag
        self.scan_frame_sent = False

    def protobuf(self, schema: str, log_ns: int, msg: Any) -> None:
        bag, n = self.bag, _stamp_ns(msg, log_ns)
        if schema == "foxglove.LocationFix":
            bag.write(rm.GNSS_TOPIC, rm.NAVSATFIX, log_ns,
                      rm.navsatfix(n, msg.frame_id or "gnss", msg.latitude, msg.longitude, msg.altitude,
                                   list(msg.position_covariance), int(msg.position_covariance_type)))
        elif schema == "foxglove.PoseInFrame":
            write_pose(bag, log_ns, n, msg.frame_id, _xyz(msg.pose.position), _q(msg.pose.orientation))
        elif schema == "foxglove.FrameTransform":
            write_tf(bag, log_ns, n, msg.parent_frame_id, msg.child_frame_id, _xyz(msg.translation),
                     _q(msg.rotation))
        elif schema == "foxglove.LaserScan":
            self.scan_frame_sent = write_scan(bag, log_ns, n, msg.start_angle, msg.end_angle, list(msg.ranges),
                                              _xyz(msg.pose.position), self.scan_frame_sent)
        elif schema == "foxglove.CompressedImage":
            bag.write(rm.IMAGE_TOPIC, rm.COMPRESSED_IMAGE, log_ns,
                      rm.compressed_image(n, msg.frame_id, msg.format, msg.data))
        elif schema == "foxglove.RawImage":
            bag.write(rm.RAW_IMAGE_TOPIC, rm.IMAGE, log_ns,
                      rm.image(n, msg.frame_id, msg.width, msg.height, msg.encoding, msg.step, msg.data))


def _convertible(topic: str, schema: str, encoding: str) -> bool:
    from av4ev_cli.log.ros2_bag import JSON_TOPICS

    return (encoding == "protobuf" and schema in PROTOBUF_TOPICS) or (encoding == "json" and topic in JSON_TOPICS)


def export_ros2(source: Path, output: Path) -> dict[str, Any]:
    """Convert the drive log ``source`` into the ROS 2 bag ``output`` (checked by the caller: not the input);
    returns a summary: counts per source topic and per written topic, topics left out, damage."""
    from av4ev_cli.log.mcap_read import one_line
    from av4ev_cli.log.recording import open_recording

    where = str(source)
    with open_recording(source, where) as rec:
        if rec.format != "MCAP" or rec.family != "foxglove":
            raise InputError("not an av4ev drive log (a Foxglove MCAP file); it is already ROS 2", where)
        meta = rec.metadata("av4ev") or {}
        taken = sorted(t.name for t in rec.topics.values() if _convertible(t.name, t.type, t.encoding))
        left_out = sorted(set(rec.topics) - set(taken))
        if not taken:
            raise InputError(f"no channel with a ROS 2 type to export; topics: {rec.listing()}", where)
        bag = Ros2Bag(output, {k: v for k, v in meta.items() if k != "config_json"})
        conv, read = _Converter(bag), dict.fromkeys(taken, 0)
        try:
            for m in rec.messages(taken):
                try:
                    msg = m.decode()
                except Exception as exc:  # noqa: BLE001 - protobuf/JSON decoders raise their own errors
                    raise InputError(f"message on {m.topic} at {m.log_time_ns} ns does not decode ({one_line(exc)})",
                                     where) from None
                if isinstance(msg, dict):
                    write_json(bag, m.topic, m.log_time_ns, msg)
                else:
                    conv.protobuf(m.type, m.log_time_ns, msg)
                read[m.topic] += 1
                bag.check()
        except BaseException:
            bag.discard()
            raise
        bag.close()
    return {"input": where, "output": str(output), "profile": "ros2", "read": read,
            "written": dict(sorted(bag.counts.items())), "left_out": left_out, "damage": rec.damage}
