"""``drive --backend replay`` of a ROS 2 recording: a --log-raw run's inputs written as the original stack would
record them (NavSatFix, Imu, AckermannDriveStamped feedback; rosbags' writer, both storages), replayed; the loop
recomputes what it did on the av4ev log itself."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, run_cli

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "log"))

import _ros2_bags as bags  # noqa: E402

from av4ev_cli.errors import ExitStatus  # noqa: E402


@pytest.fixture(scope="module")
def raw_run(tmp_path_factory) -> tuple[Path, dict]:
    """A 20 s pursuit run on the simulator with --log-raw, and its replay's summary."""
    d = tmp_path_factory.mktemp("raw")
    r = run_cli(["drive", "--mode", "pursuit", "--duration", "20", "--log-raw", "--log", d / "raw.mcap", "--json"],
                cwd=d)
    assert r.code == ExitStatus.OK, r.err
    rep = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", d / "raw.mcap",
                   "--log", d / "rep.mcap", "--json"], cwd=d)
    assert rep.code == ExitStatus.OK, rep.err
    return d / "raw.mcap", rep.json()


def _as_original_stack(raw: Path, out: Path, storage: str) -> Path:
    """The raw inputs of an av4ev log as the original stack's recording: fixes in lat/lon about the track's
    origin, the IMU's yaw as a quaternion, the MCS feedback in radians; the same log times."""
    import json

    from mcap.reader import make_reader

    from av4ev_cli.geo import local_to_geodetic
    from av4ev_cli.track import load_track

    origin = load_track(REPO / "tracks" / "purdue-gp.yaml").origin
    store = bags.typestore()
    T = store.types
    topics: dict[str, tuple[str, list]] = {"/navsatfix": ("sensor_msgs/msg/NavSatFix", []),
                                           "/imu/data": ("sensor_msgs/msg/Imu", []),
                                           "/drive_info_from_nucleo": ("ackermann_msgs/msg/AckermannDriveStamped", [])}
    with raw.open("rb") as f:
        for _, ch, m in make_reader(f).iter_messages(topics=["/raw/gnss", "/raw/imu", "/mcs/feedback"],
                                                     log_time_order=True):
            d, t = json.loads(m.data), m.log_time
            if ch.topic == "/raw/gnss":
                lat, lon, alt = local_to_geodetic(d["x_m"], d["y_m"], 0.0, origin)
                var = d["sigma_m"] ** 2
                lap = bags.Lap([t], [float(lat)], [float(lon)], [float(alt)], [0.0])
                status = {"rtk-fixed": 2, "rtk-float": 2, "gps": 0}[d["quality"]]
                topics["/navsatfix"][1].append((t, bags.navsatfix(store, lap, 0, status=status, var_m2=var)))
            elif ch.topic == "/raw/imu":
                q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(d["yaw_rad"] / 2),
                                                      w=math.cos(d["yaw_rad"] / 2))
                v = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=d["yaw_rate_radps"])
                topics["/imu/data"][1].append((t, T["sensor_msgs/msg/Imu"](
                    header=bags._header(store, t, "imu_link"), orientation=q, orientation_covariance=np.zeros(9),
                    angular_velocity=v, angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=9.81),
                    linear_acceleration_covariance=np.zeros(9))))
            else:
                drive = T["ackermann_msgs/msg/AckermannDrive"](steering_angle=math.radians(d["steer_deg"]),
                                                               steering_angle_velocity=0.0, speed=d["speed_mps"],
                                                               acceleration=0.0, jerk=0.0)
                topics["/drive_info_from_nucleo"][1].append((t, T["ackermann_msgs/msg/AckermannDriveStamped"](
                    header=bags._header(store, t, "base_link"), drive=drive)))
    return bags.write_bag(out, storage, topics)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_replay_of_the_original_stacks_recording(tmp_path, raw_run, storage):
    raw, want = raw_run
    bag = _as_original_stack(raw, tmp_path / "bag", storage)
    r = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", bag, "--log", tmp_path / "b.mcap",
                 "--json"], cwd=tmp_path)
    assert r.code == ExitStatus.OK, r.err
    got = r.json()
    assert got["ended"] == "end-of-log" and got["sim_time_s"] == pytest.approx(want["sim_time_s"], abs=0.05)
    # the same inputs up to float32 steering and a lat/lon round trip: the same run, to the mm
    assert got["rms_cross_track_error_m"] == pytest.approx(want["rms_cross_track_error_m"], abs=2e-3)
    assert got["max_cross_track_error_m"] == pytest.approx(want["max_cross_track_error_m"], abs=5e-3)
    assert got["stops"] == want["stops"]


def test_replay_needs_what_the_mode_reads(tmp_path):
    store = bags.typestore()
    T = store.types
    drive = T["ackermann_msgs/msg/AckermannDrive"](steering_angle=0.0, steering_angle_velocity=0.0, speed=1.0,
                                                   acceleration=0.0, jerk=0.0)
    msgs = [(10**18 + i * 10**7, T["ackermann_msgs/msg/AckermannDriveStamped"](
        header=bags._header(store, 10**18 + i * 10**7, "base_link"), drive=drive)) for i in range(10)]
    only_feedback = bags.write_bag(tmp_path / "fb", "sqlite3",
                                   {"/drive_info_from_nucleo": ("ackermann_msgs/msg/AckermannDriveStamped", msgs)})
    r = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", only_feedback, "--log",
                 tmp_path / "x.mcap"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1 and "GNSS fixes" in r.err
    other = bags.write_bag(tmp_path / "other", "mcap",
                           {"/status": ("ackermann_msgs/msg/AckermannDriveStamped", msgs),
                            "/also": ("ackermann_msgs/msg/AckermannDriveStamped", msgs)})
    r = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", other, "--log",
                 tmp_path / "y.mcap"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1, r.err
    assert "several feedback topics" in r.err and "--topic feedback=" in r.err
    r = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", other, "--topic", "feedback=/status",
                 "--log", tmp_path / "y.mcap"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and "GNSS fixes" in r.err  # the feedback was taken; pursuit needs fixes
    r = run_cli(["drive", "--mode", "pursuit", "--backend", "replay", "--input", other, "--topic", "gnss=/nope",
                 "--log", tmp_path / "y.mcap"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and "/nope" in r.err and "/status (ackermann" in r.err
    r = run_cli(["drive", "--mode", "pursuit", "--topic", "gnss=/fix", "--duration", "1"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and "only with --backend replay" in r.err


def test_topic_picks_a_renamed_topic(tmp_path, raw_run):
    raw, want = raw_run
    bag = _as_original_stack(raw, tmp_path / "bag", "sqlite3")
    from rosbags.rosbag2 import Reader, Writer

    renamed = tmp_path / "renamed"
    with Reader(bag) as rd, Writer(renamed, version=8) as w:
        conns = {c.id: w.add_connection("/septentrio/fix" if c.topic == "/navsatfix" else c.topic, c.msgtype,
                                        msgdef=c.msgdef.data, rihs01=c.digest) for c in rd.connections}
        fix = next(c for c in rd.connections if c.topic == "/navsatfix")
        frozen = w.add_connection("/frozen/fix", fix.msgtype, msgdef=fix.msgdef.data, rihs01=fix.digest)
        first = None
        for c, t, data in rd.messages():
            w.write(conns[c.id], t, data)
            if c.id == fix.id:
                first = first or data
                w.write(frozen, t, first)  # a second GNSS topic that never moves
    args = ["drive", "--mode", "pursuit", "--backend", "replay", "--input", renamed, "--json"]
    r = run_cli([*args, "--log", tmp_path / "b.mcap"], cwd=tmp_path)
    assert r.code == ExitStatus.USAGE and "several gnss topics (/frozen/fix, /septentrio/fix)" in r.err
    r = run_cli([*args, "--log", tmp_path / "a.mcap", "--topic", "gnss=/septentrio/fix"], cwd=tmp_path)
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["rms_cross_track_error_m"] == pytest.approx(want["rms_cross_track_error_m"], abs=2e-3)


@pytest.mark.parametrize("compressed", [False, True])
def test_reactive_replay_sees_the_recordings_frames(tmp_path, compressed):
    """The camera frames of a recording (at the OAK-D's own size, not the config's) go through perception: the
    replayed log's scans are the pipeline's scans of those very frames."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from av4ev_cli.log.images import recording_frames
    from av4ev_cli.perception.calibration import load_calibration
    from av4ev_cli.perception.pipeline import Perception

    if not bags.SHARED_OK():
        pytest.skip("../shared/data not found")
    bag = bags.original_bag(tmp_path / "bag", bags.shared(), "mcap", frames=3, compressed_images=compressed)
    r = run_cli(["drive", "--mode", "reactive", "--backend", "replay", "--input", bag, "--log", tmp_path / "r.mcap",
                 "--json"], cwd=tmp_path)
    assert r.code == ExitStatus.OK, r.err
    frames = [f.image for f in recording_frames(bag)]
    pipe = Perception(load_calibration(REPO / "calibrations" / "oakd-bev.yaml"), frames[0].shape[1], frames[0].shape[0])
    want = [np.asarray(pipe(f).ranges_m, dtype=float) for f in frames]
    with (tmp_path / "r.mcap").open("rb") as f:
        got = [np.asarray(d.ranges) for _, _, _, d in make_reader(f, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages(topics=["/perception/scan"], log_time_order=True)]
    assert len(got) == len(want) == 3
    for g, w in zip(got, want, strict=True):
        assert np.allclose(g, w, equal_nan=True)
