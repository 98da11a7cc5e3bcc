"""``--backend replay`` of a ROS 2 recording (a rosbag2 folder or ``.db3``, a ROS 2 MCAP): the original stack's
sensor topics as the loop's samples, read through the one reader interface (:mod:`av4ev_cli.log.recording`).

=========== ==================================================== ==========================================
role        topic (default) and type                             sample
=========== ==================================================== ==========================================
gnss        ``/navsatfix`` NavSatFix                             GnssFix: local ENU about the track's origin,
                                                                 quality from ``status`` and the covariance
imu         ``/imu/data`` Imu                                    ImuSample: yaw of the orientation (REP 103:
                                                                 ENU, CCW from east), ``angular_velocity.z``
feedback    ``/drive_info_from_nucleo`` AckermannDriveStamped    McsFeedback: ``speed``, ``steering_angle``
camera      ``/color/image`` Image or CompressedImage            CameraFrame at its header stamp
=========== ==================================================== ==========================================

A sample reached the loop at its log (receive) time; times are seconds after the recording's first message.
Fixes without a position (status NO_FIX) are left out, as the receiver link does.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback, Sample
from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin

ROLES = ("gnss", "imu", "feedback", "camera")
QUALITY = {"rtk-fixed": "rtk-fixed", "rtk-float": "rtk-float", "dgps": "gps", "gps": "gps"}


def _yaw(q: Any) -> float:
    """Yaw (rad, CCW about z) of a quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp_ns(msg: Any, log_ns: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    return int(st.sec) * 1_000_000_000 + int(st.nanosec) if st is not None and st.sec > 0 else log_ns


class _Samples:
    """Decoded messages -> (receive time s, sample), about ``t0_ns``."""

    def __init__(self, roles: dict[str, str], origin: Origin | None, t0_ns: int) -> None:
        self.by_topic = {topic: role for role, topic in roles.items()}
        self.origin, self.t0_ns = origin, t0_ns

    def sample(self, topic: str, msgtype: str, log_ns: int, msg: Any) -> Sample | None:
        role, t = self.by_topic[topic], (log_ns - self.t0_ns) / 1e9
        if role == "gnss":
            return self._fix(t, msg, log_ns)
        if role == "imu":
            return ImuSample(t, _yaw(msg.orientation), float(msg.angular_velocity.z))
        if role == "feedback":
            return McsFeedback(t, float(msg.drive.speed), math.degrees(float(msg.drive.steering_angle)))
        from av4ev_cli.log.images import decode_image, image_of

        data = image_of(msgtype, msg)
        img = data if not isinstance(data, (bytes, bytearray)) else decode_image(bytes(data), topic)
        return CameraFrame((_stamp_ns(msg, log_ns) - self.t0_ns) / 1e9, img)

    def _fix(self, t: float, msg: Any, log_ns: int) -> GnssFix | None:
        from av4ev_cli.geo import geodetic_to_local
        from av4ev_cli.gnss.sources.bag import NAVSATFIX, fix_from_message

        fix = fix_from_message(NAVSATFIX, msg, log_ns)
        quality = QUALITY.get(fix.quality.label)
        if quality is None or fix.lat_deg is None or fix.lon_deg is None or self.origin is None:
            return None
        x, y, _ = geodetic_to_local(fix.lat_deg, fix.lon_deg, fix.alt_m if fix.alt_m is not None else 0.0,
                                    self.origin)
        return GnssFix(t, float(x), float(y), fix.sigma_m if fix.sigma_m is not None else math.nan, quality)


def _roles(rec: Any, origin: Origin | None, overrides: dict[str, str]) -> dict[str, str]:
    from av4ev_cli.log.recording import choose

    roles = {}
    for role in ROLES:
        found = choose(rec, role, overrides, required=False)
        if found is not None:
            roles[role] = found.name
    if not roles:
        raise InputError("a ROS 2 recording with nothing to replay: no gnss (/navsatfix), imu (/imu/data), feedback "
                         f"(/drive_info_from_nucleo) or camera (/color/image) topic; topics: {rec.listing()}", rec.where)
    if "gnss" in roles and origin is None:
        raise InputError("its GNSS fixes need the track's origin (lat/lon) to replay: give a --track that has one",
                         rec.where)
    return roles


def load_ros2_recording(rec: Any, origin: Origin | None, overrides: dict[str, str] | None = None,
                        ) -> tuple[list[tuple[float, Sample]], dict[str, str]]:
    """(samples in receive-time order, metadata with ``t0_ns``) of an open ROS 2 recording; ``overrides``: the
    ``--topic`` roles (:data:`ROLES`) -> topic."""
    from av4ev_cli.log.mcap_read import one_line

    roles = _roles(rec, origin, overrides or {})
    span = rec.time_span_ns()
    t0 = span[0] if span is not None else 0
    conv, out = _Samples(roles, origin, t0), list[tuple[float, Sample]]()
    for m in rec.messages(roles.values()):
        if span is None and not out:
            conv.t0_ns = t0 = m.log_time_ns
        try:
            smp = conv.sample(m.topic, m.type, m.log_time_ns, m.decode())
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - CDR decoding, shapes of a bad message
            raise InputError(f"cannot read the message on {m.topic} at {m.log_time_ns} ns: {one_line(exc)}",
                             rec.where) from None
        if smp is not None:
            out.append(((m.log_time_ns - t0) / 1e9, smp))
    meta = {"t0_ns": str(t0), "recording": rec.format, **{f"topic_{r}": t for r, t in roles.items()}}
    return out, meta


def is_ros2(path: Path) -> bool:
    """A rosbag2 recording (folder or ``.db3``) or an MCAP file with the ``ros2`` profile."""
    from av4ev_cli.log.recording import is_rosbag2

    if is_rosbag2(path):
        return path.exists()
    try:
        with open(path, "rb") as f:
            if f.read(8)[:5] != b"\x89MCAP":
                return False
            f.seek(0)
            from mcap.reader import make_reader

            return str(make_reader(f).get_header().profile) == "ros2"
    except Exception:  # noqa: BLE001 - not readable here: the av4ev reader says why
        return False
