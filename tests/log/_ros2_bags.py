"""rosbag2 recordings as the original AV4EV ROS 2 stack writes them, made with rosbags' writer (no ROS install):
its topic names and types, header stamps from the sensor and log times a little later (the recorder's receive
time), in either storage (SQLite ``.db3`` or MCAP).

The GNSS lap is the Purdue RTK survey of ../shared/data (the outer edge, driven at a steady speed, 10 Hz NavSatFix
as the Septentrio driver publishes them: status GBAS with a 1 cm covariance for RTK); the attitude is the
survey's heading of travel as AttEuler; camera frames are rendered from the real textures with the project's
renderer, raw (``sensor_msgs/msg/Image`` bgr8) and JPEG (``CompressedImage``).
"""

from __future__ import annotations

import csv
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The Septentrio driver's AttEuler and its BlockHeader, typed here from the driver's published msg/ files (the
# test's own copy: the recordings do not depend on the project's registration of them).
ATT_EULER_MSG = {
    "septentrio_gnss_driver/msg/BlockHeader": "uint8 sync_1\nuint8 sync_2\nuint16 crc\nuint16 id\nuint8 revision\n"
                                              "uint16 length\nuint32 tow\nuint16 wnc\n",
    "septentrio_gnss_driver/msg/AttEuler": "std_msgs/Header header\nseptentrio_gnss_driver/BlockHeader block_header\n"
                                           "uint8 nr_sv\nuint8 error\nuint16 mode\nfloat32 heading\nfloat32 pitch\n"
                                           "float32 roll\nfloat32 pitch_dot\nfloat32 roll_dot\nfloat32 heading_dot\n",
}
# ackermann_msgs (ros-drivers/ackermann_msgs, msg/): the original stack's MCS topics; not in rosbags' stores.
ACKERMANN_MSG = {
    "ackermann_msgs/msg/AckermannDrive": "float32 steering_angle\nfloat32 steering_angle_velocity\nfloat32 speed\n"
                                         "float32 acceleration\nfloat32 jerk\n",
    "ackermann_msgs/msg/AckermannDriveStamped": "std_msgs/Header header\nackermann_msgs/AckermannDrive drive\n",
}
T0_NS = 1_717_250_400_000_000_000  # 2024-06-01 14:00 UTC
RECEIVE_DELAY_NS = 12_000_000  # header stamp -> the recorder's log time
SPEED_MPS = 6.0
R_EARTH_M = 6_378_137.0


def shared() -> Path:
    """../shared/data (the Purdue survey and textures), where the tests' conftest finds it."""
    from conftest import SHARED

    return SHARED


def SHARED_OK() -> bool:  # noqa: N802 - reads as the constant it stands for
    return shared().is_dir()


@dataclass
class Lap:
    """The recorded lap: times (ns, the header stamps), positions (deg, m ellipsoidal), headings (deg)."""

    stamps_ns: list[int] = field(default_factory=list)
    lat_deg: list[float] = field(default_factory=list)
    lon_deg: list[float] = field(default_factory=list)
    alt_m: list[float] = field(default_factory=list)
    heading_deg: list[float] = field(default_factory=list)


def survey(shared: Path) -> np.ndarray:
    """The surveyed outer edge: rows (lat deg, lon deg, ellipsoidal height m), closed (first row repeated)."""
    with open(shared / "purdue" / "boundary_left_rtk.csv", newline="") as f:
        rows = [(float(r["Latitude"]), float(r["Longitude"]), float(r["Ellipsoidal height"])) for r in csv.DictReader(f)]
    return np.array(rows + rows[:1])


@functools.cache
def purdue_lap(shared: Path, rate_hz: float = 10.0) -> Lap:
    """One lap of the survey at :data:`SPEED_MPS`, sampled at ``rate_hz`` (linear between survey points)."""
    pts = survey(shared)
    lat0 = math.radians(pts[0, 0])
    east = np.radians(pts[:, 1] - pts[0, 1]) * R_EARTH_M * math.cos(lat0)
    north = np.radians(pts[:, 0] - pts[0, 0]) * R_EARTH_M
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(east), np.diff(north)))])
    n = int(s[-1] / SPEED_MPS * rate_hz)
    at = np.arange(n) * SPEED_MPS / rate_hz
    lap = Lap()
    seg = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(s) - 2)
    for i, (a, k) in enumerate(zip(at, seg, strict=True)):
        f = (a - s[k]) / (s[k + 1] - s[k])
        lap.stamps_ns.append(T0_NS + int(round(i * 1e9 / rate_hz)))
        lap.lat_deg.append(float(pts[k, 0] + f * (pts[k + 1, 0] - pts[k, 0])))
        lap.lon_deg.append(float(pts[k, 1] + f * (pts[k + 1, 1] - pts[k, 1])))
        lap.alt_m.append(float(pts[k, 2] + f * (pts[k + 1, 2] - pts[k, 2])))
        lap.heading_deg.append(math.degrees(math.atan2(east[k + 1] - east[k], north[k + 1] - north[k])) % 360.0)
    return lap


def typestore():
    """Humble's types with the driver's AttEuler and ackermann_msgs (the original stack runs Humble)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in {**ATT_EULER_MSG, **ACKERMANN_MSG}.items():
        store.register(get_types_from_msg(text, name))
    return store


def _header(store, stamp_ns: int, frame: str):
    T = store.types
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9,
                                                                          nanosec=stamp_ns % 10**9), frame_id=frame)


def navsatfix(store, lap: Lap, i: int, status: int = 2, var_m2: float = 1e-4, offset_ns: int = 0):
    T = store.types
    return T["sensor_msgs/msg/NavSatFix"](
        header=_header(store, lap.stamps_ns[i] + offset_ns, "gnss"),
        status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
        latitude=lap.lat_deg[i], longitude=lap.lon_deg[i], altitude=lap.alt_m[i],
        position_covariance=np.array([var_m2, 0, 0, 0, var_m2, 0, 0, 0, 4 * var_m2]),
        position_covariance_type=2)


def att_euler(store, lap: Lap, i: int, valid: bool = True, offset_ns: int = 0):
    T = store.types
    return T["septentrio_gnss_driver/msg/AttEuler"](
        header=_header(store, lap.stamps_ns[i] + offset_ns, "gnss"),
        block_header=T["septentrio_gnss_driver/msg/BlockHeader"](sync_1=0x24, sync_2=0x40, crc=0, id=5938, revision=1,
                                                                 length=52, tow=(lap.stamps_ns[i] // 10**6) % 604_800_000,
                                                                 wnc=2317),
        nr_sv=14, error=0 if valid else 1, mode=2 if valid else 0,
        heading=np.float32(lap.heading_deg[i] if valid else -2e10), pitch=np.float32(0.3), roll=np.float32(-0.2),
        pitch_dot=np.float32(0), roll_dot=np.float32(0), heading_dot=np.float32(0))


def imu(store, stamp_ns: int, yaw_rad: float, yaw_rate_radps: float):
    """A BNO055 sample as the original stack publishes it: orientation (ENU), angular velocity; gravity."""
    T = store.types
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))
    return T["sensor_msgs/msg/Imu"](
        header=_header(store, stamp_ns, "imu_link"), orientation=q, orientation_covariance=np.zeros(9),
        angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=yaw_rate_radps),
        angular_velocity_covariance=np.zeros(9), linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9))


def ackermann(store, stamp_ns: int, steer_rad: float, speed_mps: float):
    """The MCS's feedback (or a command) as AckermannDriveStamped: steering-shaft angle (rad), speed (m/s)."""
    T = store.types
    drive = T["ackermann_msgs/msg/AckermannDrive"](steering_angle=steer_rad, steering_angle_velocity=0.0,
                                                   speed=speed_mps, acceleration=0.0, jerk=0.0)
    return T["ackermann_msgs/msg/AckermannDriveStamped"](header=_header(store, stamp_ns, "base_link"), drive=drive)


def camera_frames(shared: Path, n: int, width: int = 320, height: int = 180) -> list[np.ndarray]:
    """``n`` BGR frames of the track ahead, rendered from the real grass and asphalt textures."""
    from av4ev_cli.perception.calibration import load_calibration
    from av4ev_cli.perception.render import Scene, load_texture, render

    repo = Path(__file__).resolve().parents[2]
    cal = load_calibration(repo / "calibrations" / "oakd-bev.yaml")
    grass = load_texture(str(shared / "textures" / "grass.png"))
    asphalt = load_texture(str(shared / "textures" / "asphalt.jpg"))
    return [render(cal, width, height, grass, asphalt, Scene(curvature_1pm=0.01 * (i - n / 2), seed=i),
                   supersample=1)[0] for i in range(n)]


def image(store, img: np.ndarray, stamp_ns: int):
    T = store.types
    h, w = img.shape[:2]
    return T["sensor_msgs/msg/Image"](header=_header(store, stamp_ns, "oak_rgb_camera_optical_frame"), height=h,
                                      width=w, encoding="bgr8", is_bigendian=0, step=w * 3,
                                      data=np.ascontiguousarray(img).reshape(-1))


def compressed(store, img: np.ndarray, stamp_ns: int):
    import cv2

    T = store.types
    data = np.frombuffer(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 92])[1].tobytes(), np.uint8)
    return T["sensor_msgs/msg/CompressedImage"](header=_header(store, stamp_ns, "oak_rgb_camera_optical_frame"),
                                                format="bgr8; jpeg compressed bgr8", data=data)


def write_bag(path: Path, storage: str, topics: dict[str, tuple[str, list[tuple[int, object]]]]) -> Path:
    """A rosbag2 recording at ``path`` (a new folder): {topic: (type, [(log time ns, message)])}; ``storage``
    "sqlite3" or "mcap". Messages are written in log-time order across topics, as the recorder does."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    rows = []
    with Writer(path, version=8, storage_plugin=plugin) as w:
        for topic, (msgtype, msgs) in topics.items():
            conn = w.add_connection(topic, msgtype, typestore=store)
            rows += [(t, topic, conn, msgtype, m) for t, m in msgs]
        for t, _, conn, msgtype, m in sorted(rows, key=lambda r: (r[0], r[1])):
            w.write(conn, t, store.serialize_cdr(m, msgtype))
    return path


def original_bag(path: Path, shared: Path, storage: str, frames: int = 6, compressed_images: bool = False,
                 laps: int = 1) -> Path:
    """The original stack's recording of ``laps`` Purdue laps: /navsatfix (10 Hz, the first second without a
    fix), /atteuler (10 Hz, the first second invalid), /imu/data (10 Hz, the heading of travel as ENU yaw),
    /drive_info_from_nucleo (10 Hz, the lap's speed), /color/image (raw, or /color/image/compressed JPEG) at
    1 Hz for ``frames`` s."""
    store = typestore()
    lap = purdue_lap(shared)
    n = len(lap.stamps_ns)
    lap_ns = n * 100_000_000
    fixes, atts = [], []
    for k in range(laps):
        for i in range(n):
            t = lap.stamps_ns[i] + k * lap_ns + RECEIVE_DELAY_NS
            first_second = k == 0 and i < 10
            fixes.append((t, navsatfix(store, lap, i, status=-1 if first_second else 2, offset_ns=k * lap_ns)))
            atts.append((t + 3_000_000, att_euler(store, lap, i, valid=not first_second, offset_ns=k * lap_ns)))
    imus, feedback = [], []
    for k, (t, fix) in enumerate(fixes):
        yaw = math.radians(90.0 - lap.heading_deg[k % n])  # ENU, CCW from east (REP 103)
        prev = math.radians(90.0 - lap.heading_deg[(k - 1) % n])
        rate = math.remainder(yaw - prev, math.tau) * 10.0
        imus.append((t + 5_000_000, imu(store, fix.header.stamp.sec * 10**9 + fix.header.stamp.nanosec, yaw, rate)))
        feedback.append((t + 7_000_000, ackermann(store, t, 0.0, SPEED_MPS)))
    imgs = camera_frames(shared, frames)
    cam_type = "sensor_msgs/msg/CompressedImage" if compressed_images else "sensor_msgs/msg/Image"
    make = compressed if compressed_images else image
    cam = [(T0_NS + i * 10**9 + 30_000_000, make(store, im, T0_NS + i * 10**9)) for i, im in enumerate(imgs)]
    return write_bag(path, storage, {
        "/navsatfix": ("sensor_msgs/msg/NavSatFix", fixes),
        "/atteuler": ("septentrio_gnss_driver/msg/AttEuler", atts),
        "/imu/data": ("sensor_msgs/msg/Imu", imus),
        "/drive_info_from_nucleo": ("ackermann_msgs/msg/AckermannDriveStamped", feedback),
        "/color/image/compressed" if compressed_images else "/color/image": (cam_type, cam),
    })
