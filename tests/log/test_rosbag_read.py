"""rosbag2 recordings of the original AV4EV stack (written here with rosbags, SQLite .db3 and MCAP) read back
through every command that reads data: log info, record-waypoints --bag, tune-grass; and the bad ones refused in
one line."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _ros2_bags as bags  # noqa: E402

from av4ev_cli.errors import ExitStatus  # noqa: E402
from av4ev_cli.geo import geodetic_to_local  # noqa: E402
from av4ev_cli.polyline import distance_to_polyline  # noqa: E402
from av4ev_cli.track import load_track  # noqa: E402

STORAGES = ("sqlite3", "mcap")


@pytest.fixture(scope="module", params=STORAGES)
def recording(request, tmp_path_factory) -> tuple[str, Path]:
    """(storage, folder) of one Purdue lap with raw camera frames."""
    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    d = tmp_path_factory.mktemp(request.param)
    return request.param, bags.original_bag(d / "lap", SHARED, request.param)


def test_log_info_lists_topics_types_counts_and_span(cli, recording):
    storage, bag = recording
    lap = bags.purdue_lap(SHARED)
    s = cli("log", "info", bag, "--json").json()
    assert s["format"] == f"rosbag2 ({storage})"
    rows = {c["topic"]: (c["schema"], c["messages"]) for c in s["channels"]}
    assert rows == {"/navsatfix": ("sensor_msgs/msg/NavSatFix", len(lap.stamps_ns)),
                    "/atteuler": ("septentrio_gnss_driver/msg/AttEuler", len(lap.stamps_ns)),
                    "/imu/data": ("sensor_msgs/msg/Imu", len(lap.stamps_ns)),
                    "/drive_info_from_nucleo": ("ackermann_msgs/msg/AckermannDriveStamped", len(lap.stamps_ns)),
                    "/color/image": ("sensor_msgs/msg/Image", 6)}
    assert s["start_time_ns"] == lap.stamps_ns[0] + bags.RECEIVE_DELAY_NS
    assert s["end_time_ns"] == lap.stamps_ns[-1] + bags.RECEIVE_DELAY_NS + 7_000_000  # the last feedback
    assert s["messages"] == sum(n for _, n in rows.values())
    table = cli("log", "info", bag)
    assert table.code == ExitStatus.OK and "/atteuler" in table.err and "rosbag2" in table.err  # the table: stderr


def test_record_waypoints_reads_the_purdue_lap(cli, tmp_path, recording):
    storage, bag = recording
    out = tmp_path / "t.yaml"
    r = cli("record-waypoints", "--bag", bag, "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    n = len(bags.purdue_lap(SHARED).stamps_ns)
    assert s["rejected"]["no_fix"] == 10 and s["accepted_fixes"] == n - 10  # status -1: no fix
    assert s["bag"] == {"format": f"rosbag2 ({storage})", "topics": {"gnss": "/navsatfix", "heading": "/atteuler"},
                        "headings": n - 10, "headings_invalid": 10, "undecodable": 0}
    track = load_track(out)
    edge = bags.survey(SHARED)
    x, y, _ = geodetic_to_local(edge[:, 0], edge[:, 1], edge[:, 2], track.require_origin("the test"))
    dist = distance_to_polyline(track.xy_m, np.column_stack([x, y]), True)
    assert float(dist.max()) < 0.1 and float(np.sqrt(np.mean(dist**2))) < 0.02, dist.max()  # the survey, to cm
    assert s["length_m"] > 0.95 * float(np.hypot(np.diff(x), np.diff(y)).sum())


def test_record_waypoints_rtk_fixed_from_navsatfix_status(cli, tmp_path, recording):
    _, bag = recording
    r = cli("record-waypoints", "--bag", bag, "--min-fix", "rtk-fixed", "-o", tmp_path / "t.yaml", "--json")
    assert r.code == ExitStatus.OK and r.json()["rejected"]["below_min_fix"] == 0  # GBAS + 1 cm: RTK fixed


def test_tune_grass_reads_raw_and_compressed_frames(cli, tmp_path, recording):
    storage, bag = recording
    raw = cli("tune-grass", bag, "--json")
    assert raw.code == ExitStatus.OK, raw.err
    comp_bag = bags.original_bag(tmp_path / "c", SHARED, storage, frames=4, compressed_images=True)
    comp = cli("tune-grass", comp_bag, "--topic", "camera=/color/image/compressed", "--json")
    assert comp.code == ExitStatus.OK, comp.err
    assert raw.json()["frames"] == 6 and comp.json()["frames"] == 4
    from av4ev_cli.perception.calibration import load_calibration

    shipped = load_calibration(Path(__file__).resolve().parents[2] / "calibrations" / "oakd-bev.yaml").tau
    for r in (raw, comp):  # frames rendered from the textures the shipped calibration was tuned on
        assert abs(r.json()["tau"] - shipped) <= 10.0, r.json()["tau"]


def test_raw_frames_decode_to_the_rendered_pixels(tmp_path):
    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    from av4ev_cli.log.images import recording_frames

    bag = bags.original_bag(tmp_path / "b", SHARED, "sqlite3", frames=2)
    got = [f.image for f in recording_frames(bag)]
    want = bags.camera_frames(SHARED, 2)
    assert len(got) == 2 and all((g == w).all() for g, w in zip(got, want, strict=True))


def test_topic_override_and_missing_role(cli, tmp_path, recording):
    storage, bag = recording
    store = bags.typestore()
    lap = bags.purdue_lap(SHARED)
    fixes = [(lap.stamps_ns[i], bags.navsatfix(store, lap, i)) for i in range(40)]
    other = bags.write_bag(tmp_path / "renamed", storage, {"/septentrio/fix": ("sensor_msgs/msg/NavSatFix", fixes),
                                                          "/other/fix": ("sensor_msgs/msg/NavSatFix", fixes)})
    r = cli("record-waypoints", "--bag", other, "-o", tmp_path / "a.yaml")
    assert r.code == ExitStatus.USAGE and "several gnss topics" in r.err and "--topic gnss=" in r.err
    r = cli("record-waypoints", "--bag", other, "--topic", "gnss=/septentrio/fix", "-o", tmp_path / "a.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["accepted_fixes"] == 40 and "heading" not in r.json()["bag"]["topics"]
    r = cli("tune-grass", other)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1
    assert "no camera topic" in r.err and "/septentrio/fix (sensor_msgs/msg/NavSatFix)" in r.err
    r = cli("record-waypoints", "--bag", bag, "--topic", "pose=/gnss_ekf", "-o", tmp_path / "b.yaml")
    assert r.code == ExitStatus.USAGE and "reads gnss, heading, not pose" in r.err


# --- bad recordings: one line each, exit 2 -------------------------------------------------------------------
def _one_line(r, *needles: str) -> None:
    assert r.code == ExitStatus.USAGE, (r.code, r.err)
    assert "Traceback" not in r.err and len(r.err.strip().splitlines()) == 1, r.err
    for n in needles:
        assert n in r.err, r.err


def test_folder_without_metadata(cli, tmp_path, recording):
    storage, bag = recording
    bare = tmp_path / "bare"
    bare.mkdir()
    for f in bag.iterdir():
        if f.name != "metadata.yaml":
            (bare / f.name).write_bytes(f.read_bytes())
    for args in (("record-waypoints", "--bag", bare, "-o", tmp_path / "t.yaml"), ("log", "info", bare)):
        _one_line(cli(*args), "no metadata.yaml")


def test_truncated_db3(cli, tmp_path, recording):
    storage, bag = recording
    if storage != "sqlite3":
        pytest.skip("a .db3 is SQLite")
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "metadata.yaml").write_bytes((bag / "metadata.yaml").read_bytes())
    db3 = next(bag.glob("*.db3"))
    data = db3.read_bytes()
    (cut / db3.name).write_bytes(data[: len(data) // 2])
    for args in (("record-waypoints", "--bag", cut, "-o", tmp_path / "t.yaml"), ("log", "info", cut),
                 ("record-waypoints", "--bag", cut / db3.name, "-o", tmp_path / "t.yaml")):
        _one_line(cli(*args), "cut short")
    (cut / db3.name).write_bytes(b"")
    _one_line(cli("log", "info", cut), "not an SQLite database")


def test_unknown_type_on_a_needed_topic(cli, tmp_path, recording):
    """A recording whose AttEuler and NavSatFix are of a type nobody defines (a vendor's own message)."""
    storage, _ = recording
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg

    store = bags.typestore()
    store.register(get_types_from_msg("float64 lat\nfloat64 lon\n", "vendor_msgs/msg/Fix"))
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    path = tmp_path / "vendor"
    with Writer(path, version=8, storage_plugin=plugin) as w:
        conn = w.add_connection("/navsatfix", "vendor_msgs/msg/Fix", msgdef="", rihs01="RIHS01_" + "0" * 64)
        w.write(conn, 1, store.serialize_cdr(store.types["vendor_msgs/msg/Fix"](lat=40.4, lon=-86.9),
                                             "vendor_msgs/msg/Fix"))
    r = cli("record-waypoints", "--bag", path, "-o", tmp_path / "t.yaml")
    _one_line(r, "/navsatfix", "vendor_msgs/msg/Fix")
    assert cli("log", "info", path, "--json").json()["channels"][0]["schema"] == "vendor_msgs/msg/Fix"


def test_topic_of_the_wrong_type(cli, tmp_path, recording):
    storage, _ = recording
    store = bags.typestore()
    T = store.types
    v3, q = T["geometry_msgs/msg/Vector3"](x=0, y=0, z=9.8), T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1)
    imu = T["sensor_msgs/msg/Imu"](header=bags._header(store, 1, "imu"), orientation=q,
                                   orientation_covariance=np.zeros(9), angular_velocity=v3,
                                   angular_velocity_covariance=np.zeros(9), linear_acceleration=v3,
                                   linear_acceleration_covariance=np.zeros(9))
    path = bags.write_bag(tmp_path / "wrong", storage, {"/navsatfix": ("sensor_msgs/msg/Imu", [(1, imu)])})
    _one_line(cli("record-waypoints", "--bag", path, "-o", tmp_path / "t.yaml"),
              "/navsatfix", "it is sensor_msgs/msg/Imu")
    _one_line(cli("tune-grass", path, "--topic", "/navsatfix"), "it is sensor_msgs/msg/Imu")


def test_mcap_recording_cut_short_is_read_to_the_damage(cli, tmp_path):
    """A rosbag2 MCAP folder whose recorder was killed (no footer): read as the MCAP file up to the damage."""
    if not SHARED.is_dir():
        pytest.skip("../shared/data not found")
    bag = bags.original_bag(tmp_path / "killed", SHARED, "mcap", frames=0, laps=3)
    whole = cli("log", "info", bag, "--json").json()
    f = next(bag.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: int(len(data) * 0.6)])
    s = cli("log", "info", bag, "--json").json()
    assert s["format"] == "rosbag2 (mcap, cut short)" and s["recovered"] and s["error"]
    assert 0 < s["messages"] < whole["messages"]
    r = cli("record-waypoints", "--bag", bag, "-o", tmp_path / "t.yaml", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert "no index" in r.err and 0 < r.json()["accepted_fixes"] < 3 * len(bags.purdue_lap(SHARED).stamps_ns)
    f.write_bytes(data[:300])  # inside the first chunk
    _one_line(cli("record-waypoints", "--bag", bag, "-o", tmp_path / "u.yaml"), "not a readable MCAP file")
