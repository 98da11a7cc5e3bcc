"""The ROS 2 messages av4ev writes, built from plain values (one builder per type, shared by ``log export --ros2``
and ``drive --log-ros2``, so both write the same thing). Standard types only (ROS 2 Humble, through rosbags'
typestore, :mod:`av4ev_cli.log.ros2_types`), and on the original AV4EV stack's topic names where it had one:

=============================== ================================== ===========================================
topic                           type                               from av4ev's log
=============================== ================================== ===========================================
``/navsatfix``                  ``sensor_msgs/msg/NavSatFix``      ``/gnss/fix`` (LocationFix)
``/imu/data``                   ``sensor_msgs/msg/Imu``            ``/raw/imu`` (``--log-raw``: yaw, yaw rate)
``/ekf/pose``                   ``nav_msgs/msg/Odometry``          ``/ekf/pose`` (the EKF's pose, map frame)
``/tf``                         ``tf2_msgs/msg/TFMessage``         ``/tf`` (map -> base_link)
``/tf_static``                  ``tf2_msgs/msg/TFMessage``         the scan's reference point on the kart, once
``/perception/scan``            ``sensor_msgs/msg/LaserScan``      ``/perception/scan``
``/camera/image/compressed``    ``sensor_msgs/msg/CompressedImage````/camera/image/compressed`` (JPEG)
``/camera/image/raw``           ``sensor_msgs/msg/Image``          ``/camera/image/raw`` (``--log-raw``)
``/effective_command_to_nucleo````ackermann_msgs/msg/AckermannDriveStamped`` ``/drive/command``
``/drive_info_from_nucleo``     ``ackermann_msgs/msg/AckermannDriveStamped`` ``/mcs/feedback``
``/diagnostics``                ``diagnostic_msgs/msg/DiagnosticArray`` ``/drive/watchdog`` (stop, resume, exit)
=============================== ================================== ===========================================

Ackermann: ``steering_angle`` is the steering-shaft angle (rad, left +) and ``speed`` the speed (m/s), as the
original stack uses them. Positions stay float64 (lat/lon in degrees, local ENU metres): nothing is rounded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
IMU = "sensor_msgs/msg/Imu"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
IMAGE = "sensor_msgs/msg/Image"
ACKERMANN = "ackermann_msgs/msg/AckermannDriveStamped"
DIAGNOSTICS = "diagnostic_msgs/msg/DiagnosticArray"

GNSS_TOPIC, IMU_TOPIC, POSE_TOPIC, TF_TOPIC, TF_STATIC_TOPIC = "/navsatfix", "/imu/data", "/ekf/pose", "/tf", "/tf_static"
SCAN_TOPIC, IMAGE_TOPIC, RAW_IMAGE_TOPIC = "/perception/scan", "/camera/image/compressed", "/camera/image/raw"
COMMAND_TOPIC, FEEDBACK_TOPIC, DIAGNOSTICS_TOPIC = "/effective_command_to_nucleo", "/drive_info_from_nucleo", "/diagnostics"
BASE_FRAME, SCAN_FRAME = "base_link", "perception_scan"
GBAS_SIGMA_M = 0.5  # NavSatStatus GBAS (RTK) up to this 1-sigma, plain FIX above: the reader's rule back
WATCHDOG_NAME = "av4ev/watchdog"
LEVEL = {"stop": 2, "resume": 0, "exit": 1}  # DiagnosticStatus OK 0, WARN 1, ERROR 2


def _types() -> Any:
    from av4ev_cli.log.ros2_types import typestore

    return typestore().types


def header(stamp_ns: int, frame_id: str) -> Any:
    T = _types()
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000),
                                                                          nanosec=int(stamp_ns % 1_000_000_000)),
                                    frame_id=frame_id)


def _vec(x: float, y: float, z: float) -> Any:
    return _types()["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _quat(q: Sequence[float]) -> Any:
    return _types()["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a turn by ``yaw_rad`` about z (CCW +)."""
    return 0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)


def navsatfix(stamp_ns: int, frame_id: str, lat_deg: float, lon_deg: float, alt_m: float,
              covariance_m2: Sequence[float], covariance_type: int) -> Any:
    """A fix: status GBAS (RTK) when the covariance gives a sigma up to :data:`GBAS_SIGMA_M`, FIX above or
    without one, NO_FIX without a position."""
    T = _types()
    cov = np.zeros(9) if len(covariance_m2) != 9 else np.asarray(covariance_m2, dtype=np.float64)
    sigma = math.sqrt(max(cov[0], cov[4])) if covariance_type and math.isfinite(cov[0] + cov[4]) else math.inf
    status = -1 if not (math.isfinite(lat_deg) and math.isfinite(lon_deg)) else 2 if sigma <= GBAS_SIGMA_M else 0
    return T[NAVSATFIX](header=header(stamp_ns, frame_id), status=T["sensor_msgs/msg/NavSatStatus"](status=status,
                                                                                                   service=1),
                        latitude=float(lat_deg), longitude=float(lon_deg), altitude=float(alt_m),
                        position_covariance=cov, position_covariance_type=int(covariance_type))


def imu(stamp_ns: int, yaw_rad: float, yaw_rate_radps: float) -> Any:
    """The IMU's yaw (local ENU, CCW from east) and yaw rate; no acceleration (its covariance[0] = -1)."""
    T = _types()
    unknown = np.zeros(9)
    unknown[0] = -1.0
    return T[IMU](header=header(stamp_ns, "imu"), orientation=_quat(yaw_quat(yaw_rad)), orientation_covariance=np.zeros(9),
                  angular_velocity=_vec(0.0, 0.0, yaw_rate_radps), angular_velocity_covariance=np.zeros(9),
                  linear_acceleration=_vec(0.0, 0.0, 0.0), linear_acceleration_covariance=unknown)


def odometry(stamp_ns: int, frame_id: str, position: Sequence[float], orientation: Sequence[float]) -> Any:
    """The EKF's pose of ``base_link`` in ``frame_id`` (local ENU m); no twist (zeros), covariance unknown."""
    T = _types()
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(position[0]),
                                                                              y=float(position[1]),
                                                                              z=float(position[2])),
                                         orientation=_quat(orientation)), covariance=np.zeros(36))
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=_vec(0, 0, 0), angular=_vec(0, 0, 0)), covariance=np.zeros(36))
    return T[ODOMETRY](header=header(stamp_ns, frame_id), child_frame_id=BASE_FRAME, pose=pose, twist=twist)


def tf(stamp_ns: int, parent: str, child: str, translation: Sequence[float], rotation: Sequence[float]) -> Any:
    """A TFMessage of one transform ``parent`` -> ``child``."""
    T = _types()
    ts = T["geometry_msgs/msg/TransformStamped"](
        header=header(stamp_ns, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=_vec(*translation), rotation=_quat(rotation)))
    return T[TF](transforms=[ts])


def laser_scan(stamp_ns: int, start_rad: float, end_rad: float, ranges_m: Sequence[float]) -> Any:
    """The perception scan in :data:`SCAN_FRAME` (at its reference point, on ``/tf_static``); NaN: no return."""
    r = np.asarray(ranges_m, dtype=np.float32)
    finite = r[np.isfinite(r)]
    step = (end_rad - start_rad) / (len(r) - 1) if len(r) > 1 else 0.0
    return _types()[LASER_SCAN](header=header(stamp_ns, SCAN_FRAME), angle_min=float(start_rad),
                                angle_max=float(end_rad), angle_increment=float(step), time_increment=0.0,
                                scan_time=0.0, range_min=0.0, range_max=float(finite.max()) if finite.size else 0.0,
                                ranges=r, intensities=np.zeros(0, dtype=np.float32))


def compressed_image(stamp_ns: int, frame_id: str, fmt: str, data: bytes) -> Any:
    return _types()[COMPRESSED_IMAGE](header=header(stamp_ns, frame_id), format=fmt,
                                      data=np.frombuffer(bytes(data), dtype=np.uint8))


def image(stamp_ns: int, frame_id: str, width: int, height: int, encoding: str, step: int, data: bytes) -> Any:
    return _types()[IMAGE](header=header(stamp_ns, frame_id), height=int(height), width=int(width),
                           encoding=encoding, is_bigendian=0, step=int(step),
                           data=np.frombuffer(bytes(data), dtype=np.uint8))


def ackermann(stamp_ns: int, steer_deg: float | None, speed_mps: float | None) -> Any:
    """A command or the MCS's feedback: steering-shaft angle (deg in, rad out, left +) and speed (m/s)."""
    T = _types()
    steer = math.radians(steer_deg) if steer_deg is not None else math.nan
    drive = T["ackermann_msgs/msg/AckermannDrive"](steering_angle=steer, steering_angle_velocity=0.0,
                                                   speed=float(speed_mps) if speed_mps is not None else math.nan,
                                                   acceleration=0.0, jerk=0.0)
    return T[ACKERMANN](header=header(stamp_ns, BASE_FRAME), drive=drive)


def diagnostics(stamp_ns: int, event: dict[str, Any]) -> Any:
    """A watchdog event (``event``: stop with its causes, resume, exit with the stops sent) as one status."""
    T = _types()
    kind = str(event.get("event", ""))
    values = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=", ".join(map(str, v)) if isinstance(v, list) else str(v))
              for k, v in event.items() if k not in ("event", "t_s")]
    status = T["diagnostic_msgs/msg/DiagnosticStatus"](level=LEVEL.get(kind, 1), name=WATCHDOG_NAME,
                                                       message=kind, hardware_id="av4ev", values=values)
    return T[DIAGNOSTICS](header=header(stamp_ns, ""), status=[status])
