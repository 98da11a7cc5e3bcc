"""``av4ev log export --ros2`` and ``drive --log-ros2``: a drive log as a ROS 2 bag, read back with rosbags and with
mcap-ros2-support's decoder (neither through av4ev's reader): every message decodes, counts and stamps are the
source log's, positions agree to 1 mm; the live sink writes the very bytes the export writes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import run_cli

from av4ev_cli.errors import ExitStatus

# source topic -> exported topic (the types: av4ev_cli.log.ros2_messages)
MAPPED = {"/gnss/fix": "/navsatfix", "/ekf/pose": "/ekf/pose", "/tf": "/tf", "/perception/scan": "/perception/scan",
          "/camera/image/compressed": "/camera/image/compressed", "/camera/image/raw": "/camera/image/raw",
          "/drive/command": "/effective_command_to_nucleo", "/mcs/feedback": "/drive_info_from_nucleo",
          "/drive/watchdog": "/diagnostics", "/raw/imu": "/imu/data"}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, Path]:
    """(Foxglove log, its live ROS 2 bag) of six simulated seconds of reactive driving with --log-raw."""
    d = tmp_path_factory.mktemp("run")
    r = run_cli(["drive", "--mode", "reactive", "--duration", "6", "--log-raw", "--log", d / "run.mcap",
                 "--log-ros2", d / "live_ros2.mcap", "--json"], cwd=d)
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["log_ros2_path"] == str(d / "live_ros2.mcap")
    return d / "run.mcap", d / "live_ros2.mcap"


@pytest.fixture(scope="module")
def exported(run) -> tuple[Path, dict]:
    log, _ = run
    out = log.with_name("run_ros2.mcap")
    r = run_cli(["log", "export", log, "--ros2", "--json"], cwd=log.parent)  # default name: RUN_ros2.mcap
    assert r.code == ExitStatus.OK, r.err
    return out, r.json()


def _source(log: Path) -> dict[str, list[tuple[int, object]]]:
    """{topic: [(log time, decoded)]} of the Foxglove log, read with mcap's own readers."""
    import json

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list[tuple[int, object]]] = {}
    with log.open("rb") as f:
        for sc, ch, m in make_reader(f).iter_messages(topics=list(MAPPED), log_time_order=True):
            out.setdefault(ch.topic, []).append((m.log_time, (sc, ch, m.data)))
    dec = DecoderFactory()
    for topic, rows in out.items():
        decoded = []
        for t, (sc, ch, data) in rows:
            decoded.append((t, json.loads(data) if ch.message_encoding == "json"
                            else dec.decoder_for(ch.message_encoding, sc)(data)))
        out[topic] = decoded
    return out


def _with_mcap_ros2(bag: Path) -> dict[str, list[tuple[int, object]]]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[int, object]]] = {}
    with bag.open("rb") as f:
        for _, ch, m, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                log_time_order=True):
            out.setdefault(ch.topic, []).append((m.log_time, msg))
    return out


def _with_rosbags(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """Decoded by rosbags from the definitions the file carries (an empty typestore: nothing of av4ev's)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        for conn, t, data in reader.messages():
            out.setdefault(conn.topic, []).append((t, store.deserialize_cdr(data, conn.msgtype)))
    return out


def test_the_file_is_a_ros2_bag(exported):
    from mcap.reader import make_reader

    bag, summary = exported
    with bag.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        s = reader.get_summary()
    assert {ch.message_encoding for ch in s.channels.values()} == {"cdr"}
    assert {sc.encoding for sc in s.schemas.values()} == {"ros2msg"}
    for sc in s.schemas.values():
        text = sc.data.decode()
        assert "MSG: std_msgs/Header" in text or "Header" not in text, sc.name  # full definitions, dependencies too
    for ch in s.channels.values():
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert isinstance(qos, list) and qos[0]["reliability"] == 1
        assert qos[0]["durability"] == (1 if ch.topic == "/tf_static" else 2)
    types = {ch.topic: s.schemas[ch.schema_id].name for ch in s.channels.values()}
    assert types["/navsatfix"] == "sensor_msgs/msg/NavSatFix" and types["/ekf/pose"] == "nav_msgs/msg/Odometry"
    assert types["/effective_command_to_nucleo"] == types["/drive_info_from_nucleo"] == \
        "ackermann_msgs/msg/AckermannDriveStamped"
    assert types["/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray" and types["/tf"] == "tf2_msgs/msg/TFMessage"
    assert types["/imu/data"] == "sensor_msgs/msg/Imu" and types["/camera/image/raw"] == "sensor_msgs/msg/Image"
    assert set(summary["left_out"]) == {"/drive/timing", "/scene", "/sim/truth", "/raw/gnss", "/lap",
                                          "/lap/delta"}


@pytest.mark.parametrize("reader", [_with_rosbags, _with_mcap_ros2])
def test_round_trip_counts_stamps_positions(run, exported, reader):
    log, _ = run
    bag, summary = exported
    src, got = _source(log), reader(bag)
    assert {MAPPED[t] for t in src} | {"/tf_static"} == set(got)
    for topic, rows in src.items():
        out = got[MAPPED[topic]]
        assert [t for t, _ in out] == [t for t, _ in rows], topic  # every message, at its log time
        assert summary["read"][topic] == len(rows)
        for (t, a), (_, b) in zip(rows, out, strict=True):
            stamp = b.header.stamp.sec * 10**9 + b.header.stamp.nanosec if hasattr(b, "header") else None
            if isinstance(a, dict):
                assert stamp is None or stamp == t
            else:
                want = a.timestamp.seconds * 10**9 + a.timestamp.nanos if a.HasField("timestamp") else t
                assert (stamp if stamp is not None else b.transforms[0].header.stamp.sec * 10**9
                        + b.transforms[0].header.stamp.nanosec) == want, topic
            _same(topic, a, b)


def _same(topic: str, a, b) -> None:
    """The exported message ``b`` says what the source message ``a`` says (positions to 1 mm)."""
    if topic == "/gnss/fix":
        north = (b.latitude - a.latitude) * 111_320.0
        east = (b.longitude - a.longitude) * 111_320.0 * math.cos(math.radians(a.latitude))
        assert math.hypot(north, east) < 1e-3 and abs(b.altitude - a.altitude) < 1e-3
        assert b.status.status == 2  # the simulator's RTK: GBAS, read back as RTK fixed
    elif topic in ("/ekf/pose", "/tf"):
        p = b.pose.pose.position if topic == "/ekf/pose" else b.transforms[0].transform.translation
        q = a.pose.position if topic == "/ekf/pose" else a.translation
        assert math.hypot(p.x - q.x, p.y - q.y) < 1e-3
    elif topic == "/perception/scan":
        r = np.asarray(b.ranges, dtype=float)
        assert np.allclose(r, np.asarray(a.ranges), atol=1e-3, equal_nan=True) and b.angle_min == pytest.approx(a.start_angle)
    elif topic == "/camera/image/compressed":
        assert bytes(b.data) == bytes(a.data) and b.format == a.format
    elif topic == "/camera/image/raw":
        assert bytes(b.data) == bytes(a.data) and (b.width, b.height, b.encoding) == (a.width, a.height, a.encoding)
    elif topic in ("/drive/command", "/mcs/feedback"):
        assert b.drive.speed == pytest.approx(a["speed_mps"], abs=1e-5)
        assert b.drive.steering_angle == pytest.approx(math.radians(a["steer_deg"]), abs=1e-6)
    elif topic == "/drive/watchdog":
        assert b.status[0].message == a["event"] and b.status[0].name == "av4ev/watchdog"
    elif topic == "/raw/imu":
        assert b.angular_velocity.z == pytest.approx(a["yaw_rate_radps"])
        assert 2 * math.atan2(b.orientation.z, b.orientation.w) == pytest.approx(a["yaw_rad"])


def test_live_sink_writes_what_the_export_writes(run, exported):
    from mcap.reader import make_reader

    def messages(p: Path) -> dict[str, list[tuple[int, bytes]]]:
        out: dict[str, list[tuple[int, bytes]]] = {}
        with p.open("rb") as f:
            for _, ch, m in make_reader(f).iter_messages(log_time_order=True):
                out.setdefault(ch.topic, []).append((m.log_time, bytes(m.data)))
        return out

    live, export = messages(run[1]), messages(exported[0])
    assert set(live) == set(export)
    for topic in live:
        assert live[topic] == export[topic], topic  # the same CDR bytes at the same log times


def test_record_waypoints_reads_the_export_as_the_log(cli, tmp_path, run, exported):
    a = cli("record-waypoints", "--bag", run[0], "-o", tmp_path / "a.yaml", "--json").json()
    b = cli("record-waypoints", "--bag", exported[0], "-o", tmp_path / "b.yaml", "--json").json()
    assert a["accepted_fixes"] == b["accepted_fixes"] > 0 and a["length_m"] == pytest.approx(b["length_m"], abs=1e-3)
    assert b["bag"]["topics"] == {"gnss": "/navsatfix"}


def test_export_never_overwrites_its_input(cli, tmp_path, run):
    log = run[0]
    before = log.read_bytes()
    r = cli("log", "export", log, "--ros2", "-o", log)
    assert r.code == ExitStatus.USAGE and "same file as the input" in r.err
    out = tmp_path / "x.mcap"
    out.write_bytes(b"keep")
    r = cli("log", "export", log, "--ros2", "-o", out)
    assert r.code == ExitStatus.USAGE and "--force" in r.err and out.read_bytes() == b"keep"
    assert cli("log", "export", log, "--ros2", "-o", out, "--force").code == ExitStatus.OK
    assert out.read_bytes()[:5] == b"\x89MCAP" and log.read_bytes() == before
    r = cli("log", "export", log, "-o", tmp_path / "y.mcap")
    assert r.code == ExitStatus.USAGE and "--ros2" in r.err and not (tmp_path / "y.mcap").exists()
    r = cli("log", "export", out, "--ros2", "-o", tmp_path / "z.mcap")  # a ROS 2 bag is not exported again
    assert r.code == ExitStatus.USAGE and "already ROS 2" in r.err and len(r.err.strip().splitlines()) == 1


def test_export_of_a_log_cut_short(cli, tmp_path, run):
    data = run[0].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    r = cli("log", "export", cut, "--ros2", "-o", tmp_path / "c.mcap", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["damage"] and s["read"]["/gnss/fix"] > 0
    assert sum(len(v) for v in _with_mcap_ros2(tmp_path / "c.mcap").values()) == sum(s["written"].values())
