"""``av4ev laps`` (issue 19) on drive sim logs made here and on GNSS recordings: the lap rule is drive's, the
delta at the finish is the difference of the lap times, sectors add up, the theoretical best is the sum of
the best sectors; the outputs and bad input."""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from av4ev_cli.errors import ExitStatus

DRIVE = ("drive", "--mode", "pursuit", "--max-speed", "5", "--json")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict:
    """Two drive sim logs: 2 laps at 5 m/s (seed 7) and 1 lap at 4.5 m/s (seed 3), with drive's summaries."""
    folder = tmp_path_factory.mktemp("laps")
    out = {"folder": folder}
    for name, extra in (("fast", ["--laps", "2", "--seed", "7"]), ("slow", ["--laps", "1", "--seed", "3",
                                                                           "--max-speed", "4.5"])):
        log = folder / f"{name}.mcap"
        r = run_cli([*DRIVE, *extra, "--log", str(log)], cwd=folder)
        assert r.code == ExitStatus.OK, r.err
        out[name] = (log, r.json())
    return out


def test_on_a_drive_log_the_laps_and_sectors_are_drives_own(cli, runs):
    log, summary = runs["fast"]
    r = cli("laps", log, "--json")
    assert r.code == ExitStatus.OK, r.err
    run = r.json()["runs"][0]
    assert [lap["lap_time_s"] for lap in run["laps"]] == summary["lap_times_s"]
    assert [lap["sector_times_s"] for lap in run["laps"]] == summary["sector_times_s"]
    assert r.json()["raceline_lap_time_s"] == summary["raceline_lap_time_s"]
    assert run["kind"] == "drive log" and run["warning"] is None and r.err == ""


def test_delta_at_the_finish_sectors_and_the_theoretical_best(runs):
    from av4ev_cli.analysis.analyse import LapsRequest, analyse
    from av4ev_cli.resources import SearchPath

    folder = runs["folder"]
    tracks, cals = (SearchPath.default(k, folder, Path("/nonexistent")) for k in ("tracks", "calibrations"))
    for reference in ("best", "plan", f"{runs['slow'][0]}:1"):
        res = analyse(LapsRequest([runs["fast"][0], runs["slow"][0]], reference=reference), tracks, cals)
        ref = res.reference.profile
        length = res.course.distance.length_m
        for run in res.runs:
            for lap in run.laps:
                assert abs((lap.profile.at(length) - ref.at(length)) - (lap.lap_time_s - ref.lap_time_s)) < 1e-3
                assert abs(math.fsum(lap.sector_times_s) - lap.lap_time_s) < 1e-9
            best = run.best_sectors_s()
            assert run.theoretical_best_s() == pytest.approx(math.fsum(best), abs=1e-12)
            assert run.theoretical_best_s() <= run.best.lap_time_s + 1e-12
            for j, b in enumerate(best):
                assert b == min(lap.sector_times_s[j] for lap in run.laps)
    assert res.reference.keys == {"kind": "log", "source": str(runs["slow"][0]), "lap": 1,
                                  "lap_time_s": round(runs["slow"][1]["lap_times_s"][0], 3)}


def test_several_runs_are_compared_best_lap_against_best_lap(cli, runs):
    fast, slow = runs["fast"], runs["slow"]
    r = cli("laps", slow[0], fast[0], "--json")
    assert r.code == ExitStatus.OK, r.err
    cmp = r.json()["comparison"]
    best_fast, best_slow = min(fast[1]["lap_times_s"]), min(slow[1]["lap_times_s"])
    assert cmp["fastest"] == str(fast[0]) and cmp["best_lap_time_s"] == best_fast
    other = cmp["others"][0]
    assert other["slower_by_s"] == pytest.approx(best_slow - best_fast, abs=1e-3)
    k_fast = fast[1]["lap_times_s"].index(best_fast)
    expected = [a - b for a, b in zip(slow[1]["sector_times_s"][0], fast[1]["sector_times_s"][k_fast], strict=True)]
    assert other["sector_differences_s"] == pytest.approx(expected, abs=2e-3)
    text = cli("laps", slow[0], fast[0])
    assert f"fast.mcap is faster than slow.mcap by {other['slower_by_s']:.3f} s" in text.err


def test_the_csv_is_every_lap_on_distance_and_the_plot_one_page(cli, runs, tmp_path):
    log, summary = runs["fast"]
    csv, png = tmp_path / "laps.csv", tmp_path / "laps.png"
    r = cli("laps", log, "--csv", csv, "--plot", png, "--reference", "plan", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = csv.read_text().splitlines()
    assert rows[0] == "source,lap,s_m,t_s,x_m,y_m,speed_mps,delta_s,lateral_m"
    data = np.array([[float(v) for v in row.split(",")[1:]] for row in rows[1:]])
    plan = r.json()["raceline_lap_time_s"]
    for k, lap_s in enumerate(summary["lap_times_s"]):
        lap = data[data[:, 0] == k + 1]
        assert np.all(np.diff(lap[:, 1]) > 0) and np.all(np.diff(lap[:, 2]) >= 0)  # distance and time go on
        assert lap[-1, 2] == pytest.approx(lap_s, abs=1e-3)
        assert lap[-1, 6] == pytest.approx(lap_s - plan, abs=2e-3)  # the delta at the finish
    again = cli("laps", log, "--csv", csv)
    assert again.code == ExitStatus.USAGE and "--force" in again.err
    assert cli("laps", log, "--csv", log, "--force").code == ExitStatus.USAGE  # never the input
    assert cli("laps", log, "--csv", csv, "--force").code == ExitStatus.OK


@pytest.mark.parametrize("reference, what", [("fastest", "expected best, plan, LOG or LOG:LAP"),
                                             ("{log}:9", "lap 9 is out of range"), ("{log}:0", "LAP counts from 1")])
def test_a_bad_reference_is_one_line_and_exit_2(cli, runs, reference, what):
    log = runs["fast"][0]
    r = cli("laps", log, "--reference", reference.format(log=log))
    assert r.code == ExitStatus.USAGE and what in r.err and len(r.err.strip().splitlines()) == 1, r.err


def test_a_cut_log_is_analysed_to_the_cut_with_one_warning(cli, runs, tmp_path):
    log, summary = runs["fast"]
    cut = tmp_path / "cut.mcap"
    data = log.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.8)])
    r = cli("laps", cut, "--json")
    assert r.code == ExitStatus.OK, r.err
    run = r.json()["runs"][0]
    assert run["laps"][0]["lap_time_s"] == summary["lap_times_s"][0]
    assert r.err.count("warning:") == 1 and "cut short" in r.err and run["warning"] is not None


@pytest.mark.parametrize("content, what", [(b"", "empty file"), (b"\x00garbage\xff" * 50, "no GNSS fixes"),
                                           (b"$GPGGA,nan,nan,N,nan,E,1,08,0.9,nan,M,,M,,*47\r\n", "no GNSS fixes"),
                                           (b"\x89MCAP0\r\n" + b"\x00" * 40, "")])
def test_unreadable_sources_are_one_line_and_exit_2(cli, tmp_path, content, what):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(content)
    r = cli("laps", bad, "--track", "purdue-gp")
    assert r.code == ExitStatus.USAGE and what in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert "Traceback" not in r.err
    assert cli("laps", tmp_path / "missing.mcap").code == ExitStatus.USAGE


def test_a_log_without_poses_is_refused(cli, tmp_path):
    from mcap.writer import Writer

    log = tmp_path / "empty.mcap"
    with open(log, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("av4ev", {"t0_ns": "0", "track": "purdue-gp"})
        w.finish()
    r = cli("laps", log)
    assert r.code == ExitStatus.USAGE and "the log has no poses" in r.err


def _lap_fixes(folder: Path, speed_mps: float, laps: float, rate_hz: float = 10.0, start_m: float = 30.0):
    """(times s, lat, lon, lap length m) of a drive along purdue-gp's centre line at ``speed_mps``."""
    from av4ev_cli.geo import local_to_geodetic
    from av4ev_cli.resources import SearchPath, open_track

    track = open_track("purdue-gp", SearchPath.default("tracks", folder, Path("/nonexistent")))
    xy = np.vstack([track.xy_m, track.xy_m[:1]])
    s = np.concatenate([track.s_m, [track.length_m]])
    t = np.arange(0.0, laps * track.length_m / speed_mps, 1 / rate_hz)
    along = np.mod(start_m + speed_mps * t, track.length_m)
    lat, lon, _ = local_to_geodetic(np.interp(along, s, xy[:, 0]), np.interp(along, s, xy[:, 1]), 0.0,
                                    track.require_origin("the test"))
    return t, lat, lon, track.length_m


T0 = dt.datetime(2026, 6, 1, 14, 0, 0, tzinfo=dt.UTC)


def write_nmea(path: Path, t, lat, lon, speed_mps: float) -> None:
    from av4ev_cli.gnss.fix import FixQuality
    from av4ev_cli.gnss.nmea_write import epoch

    path.write_bytes(b"".join(epoch(T0 + dt.timedelta(seconds=float(k)), float(a), float(b), 180.0,
                                    FixQuality.RTK_FIXED, speed_mps) for k, a, b in zip(t, lat, lon, strict=True)))


def write_gpsd(path: Path, t, lat, lon, speed_mps: float) -> None:
    import json

    lines = [json.dumps({"class": "VERSION", "release": "3.25"})]
    lines += [json.dumps({"class": "TPV", "mode": 3, "status": 3, "time": (T0 + dt.timedelta(seconds=float(k)))
                          .isoformat().replace("+00:00", "Z"), "lat": float(a), "lon": float(b), "altHAE": 180.0,
                          "speed": speed_mps}) for k, a, b in zip(t, lat, lon, strict=True)]
    path.write_text("\n".join(lines) + "\n")


def write_locationfix_mcap(path: Path, t, lat, lon, speed_mps: float) -> None:
    import json

    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/gnss/fix", "json", w.register_schema("foxglove.LocationFix", "jsonschema",
                                                                          b'{"type":"object"}'))
        for k, a, b in zip(t, lat, lon, strict=True):
            t_ns = 1_780_000_000_000_000_000 + round(float(k) * 1e9)
            msg = {"timestamp": {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}, "frame_id": "gnss",
                   "latitude": float(a), "longitude": float(b), "altitude": 180.0,
                   "position_covariance": [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3], "position_covariance_type": 2}
            w.add_message(cid, log_time=t_ns, data=json.dumps(msg).encode(), publish_time=t_ns)
        w.finish()


def _ros2_bags():
    """tests/log/_ros2_bags.py: recordings as the original ROS 2 stack writes them."""
    import importlib
    import sys

    folder = str(Path(__file__).resolve().parents[1] / "log")
    if folder not in sys.path:
        sys.path.insert(0, folder)
    return importlib.import_module("_ros2_bags")


def _write_rosbag2(storage: str):
    def write(path: Path, t, lat, lon, speed_mps: float) -> None:
        """The original stack's /navsatfix (RTK fixed: status 2) at the fixes' times, in a rosbag2 folder."""
        bags = _ros2_bags()
        store = bags.typestore()
        t0_ns = 1_780_000_000_000_000_000
        lap = bags.Lap([t0_ns + round(float(k) * 1e9) for k in t], [float(a) for a in lat], [float(b) for b in lon],
                       [180.0] * len(t), [0.0] * len(t))
        path.unlink(missing_ok=True)
        bags.write_bag(path, storage, {"/navsatfix": ("sensor_msgs/msg/NavSatFix", [
            (stamp + bags.RECEIVE_DELAY_NS, bags.navsatfix(store, lap, i)) for i, stamp in enumerate(lap.stamps_ns)])})
    write.__name__ = f"write_rosbag2_{storage}"
    return write


@pytest.mark.parametrize("write", [write_nmea, write_gpsd, write_locationfix_mcap, _write_rosbag2("sqlite3"),
                                   _write_rosbag2("mcap")], ids=lambda w: w.__name__)
def test_a_recording_at_a_known_constant_speed_gives_its_known_lap_time(cli, tmp_path, write):
    rec = tmp_path / "person.rec"
    t, lat, lon, length = _lap_fixes(tmp_path, 4.0, 2.3)
    write(rec, t, lat, lon, 4.0)
    r = cli("laps", rec, "--track", "purdue-gp", "--json")
    assert r.code == ExitStatus.OK, r.err
    run = r.json()["runs"][0]
    assert run["laps_completed"] == 1  # an out-lap (it starts 30 m in), one lap, the in-lap
    assert run["laps"][0]["lap_time_s"] == pytest.approx(length / 4.0, abs=0.01)
    assert sum(run["laps"][0]["sector_times_s"]) == pytest.approx(length / 4.0, abs=0.01)
    assert [p["kind"] for p in run["partial_laps"]] == ["out", "in"]
    assert run["laps"][0]["top_speed_mps"] == pytest.approx(4.0, abs=0.05)
    assert run["laps"][0]["max_offset_m"] < 3.0  # the centre line, not the race line
    assert not run["laps"][0]["interpolated"] and run["laps"][0]["gaps_s"] == []  # fixes 0.1 s apart: no gap
    assert cli("laps", rec).code == ExitStatus.USAGE  # which track: a recording does not say
    if rec.is_dir():  # a ROS 2 recording: its fix topic by role, as record-waypoints --bag takes it
        assert cli("laps", rec, "--track", "purdue-gp", "--topic", "gnss=/navsatfix").code == ExitStatus.OK
        r = cli("laps", rec, "--track", "purdue-gp", "--topic", "gnss=/fix")
        assert r.code == ExitStatus.USAGE and "/fix" in r.err and "/navsatfix" in r.err, r.err


def test_a_person_and_the_kart_compared(cli, tmp_path, runs):
    rec = tmp_path / "person.nmea"
    t, lat, lon, length = _lap_fixes(tmp_path, 3.0, 2.2)
    write_nmea(rec, t, lat, lon, 3.0)
    r = cli("laps", runs["fast"][0], rec, "--json")  # the track from the drive log
    assert r.code == ExitStatus.OK, r.err
    cmp = r.json()["comparison"]
    assert cmp["fastest"] == str(runs["fast"][0])
    assert cmp["others"][0]["slower_by_s"] == pytest.approx(length / 3.0 - min(runs["fast"][1]["lap_times_s"]),
                                                            abs=0.02)


def test_a_recording_from_elsewhere_has_no_lap_and_says_how_far(cli, shared_data):
    r = cli("laps", shared_data / "nmea" / "ublox-zed-f9p_hpg1.11.log", "--track", "purdue-gp")
    assert r.code == ExitStatus.FAILED and "no lap" in r.err and "outside purdue-gp's edges" in r.err, r.err
    r = cli("laps", shared_data / "nmea" / "telit-he910.log", "--track", "purdue-gp")
    assert r.code == ExitStatus.FAILED and "no lap" in r.err, r.err


def test_a_gap_in_the_fixes_is_marked_and_the_line_timed_across_it(cli, tmp_path):
    rec = tmp_path / "gap.nmea"
    t, lat, lon, length = _lap_fixes(tmp_path, 4.0, 2.3)
    first_crossing_s = (length - 30.0) / 4.0
    keep = np.abs(t - first_crossing_s) > 1.0  # 2 s without a fix across the start/finish line
    write_nmea(rec, t[keep], lat[keep], lon[keep], 4.0)
    r = cli("laps", rec, "--track", "purdue-gp", "--json")
    assert r.code == ExitStatus.OK, r.err
    lap = r.json()["runs"][0]["laps"][0]
    assert lap["interpolated"] and len(lap["gaps_s"]) == 1
    assert lap["gaps_s"][0][1] - lap["gaps_s"][0][0] == pytest.approx(2.1, abs=0.01)
    assert lap["lap_time_s"] == pytest.approx(length / 4.0, abs=0.01)  # interpolated, not the next fix's time


def test_the_drive_log_has_its_laps_on_lap_and_the_live_delta(runs):
    import json

    from mcap.reader import make_reader

    log, summary = runs["fast"]
    with open(log, "rb") as f:
        msgs = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages(topics=["/lap", "/lap/delta"])]
    events = [d for t, d in msgs if t == "/lap"]
    assert [d["time_s"] for d in events if d["event"] == "lap"] == pytest.approx(summary["lap_times_s"], abs=1e-6)
    sectors = [[d["time_s"] for d in events if d["event"] == "sector" and d["lap"] == k + 1] for k in range(2)]
    assert sectors == [pytest.approx(s, abs=1e-6) for s in summary["sector_times_s"]]
    deltas = [d for t, d in msgs if t == "/lap/delta"]
    assert all(d["delta_best_s"] is None for d in deltas if d["lap"] == 1)  # no best lap yet
    last_of_lap2 = [d for d in deltas if d["lap"] == 2][-1]  # the tick before lap 2 ends: its predicted delta
    lap1, lap2 = summary["lap_times_s"]
    assert last_of_lap2["delta_best_s"] == pytest.approx(lap2 - lap1, abs=0.05)
    # drive's lap rule ends a lap at the nearest centre-line vertex (about a metre apart), the plan at the line
    # itself: a few hundredths of a second apart at 5 m/s
    assert last_of_lap2["delta_plan_s"] == pytest.approx(lap2 - summary["raceline_lap_time_s"], abs=0.15)


@pytest.mark.parametrize("args, what", [(["--sectors", "lots"], "--sectors"), (["--max-speed", "nan"], "--max-speed"),
                                        (["--plot", "{log}"], "plot file must end in .png"),
                                        (["--raceline", "{log}"], "")])
def test_bad_options_are_one_line_and_exit_2(cli, runs, args, what):
    log = runs["fast"][0]
    r = cli("laps", log, *[a.format(log=log) for a in args])
    assert r.code == ExitStatus.USAGE and what in r.err and len(r.err.strip().splitlines()) == 1, r.err


def test_the_tracks_own_sectors_in_drive_and_laps_and_n_equal_sectors(cli, tmp_path, runs):
    from conftest import REPO

    (tmp_path / "tracks").mkdir()
    text = (REPO / "tracks" / "purdue-gp.yaml").read_text()
    (tmp_path / "tracks" / "purdue-sectors.yaml").write_text(text + "sectors: [100, 200, 300]\n")
    log = tmp_path / "s.mcap"
    r = cli("drive", "--mode", "pursuit", "--track", "purdue-sectors", "--laps", "1", "--max-speed", "5", "--json",
            "--log", log)
    assert r.code == ExitStatus.OK, r.err
    summary = r.json()
    assert len(summary["sector_times_s"][0]) == 4
    laps = cli("laps", log, "--json", cwd=tmp_path / "tracks").json()  # the track the log carries
    assert laps["track"] == "purdue-gp" and laps["sector_lines_m"] == [100.0, 200.0, 300.0]
    assert laps["runs"][0]["laps"][0]["sector_times_s"] == summary["sector_times_s"][0]
    five = cli("laps", runs["fast"][0], "--sectors", "5", "--json").json()
    for lap, lap_s in zip(five["runs"][0]["laps"], runs["fast"][1]["lap_times_s"], strict=True):
        assert len(lap["sector_times_s"]) == 5 and lap["lap_time_s"] == lap_s
        assert sum(lap["sector_times_s"]) == pytest.approx(lap_s, abs=3e-3)  # five values rounded to 1 ms


def _without(log: Path, out: Path, drop: set[str]) -> None:
    """A copy of ``log`` without the topics ``drop`` (a log from before they existed)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(log, "rb") as f, open(out, "wb") as g:
        reader, w = make_reader(f), Writer(g)
        w.start()
        for m in reader.iter_metadata():
            w.add_metadata(m.name, dict(m.metadata))
        for a in reader.iter_attachments():
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for sc, ch, msg in reader.iter_messages():
            if ch.topic in drop:
                continue
            if sc is not None and sc.id not in schemas:
                schemas[sc.id] = w.register_schema(sc.name, sc.encoding, sc.data)
            if ch.id not in channels:
                channels[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                     schemas.get(ch.schema_id, 0), dict(ch.metadata))
            w.add_message(channels[ch.id], msg.log_time, msg.data, msg.publish_time)
        w.finish()


def test_an_older_log_without_lap_delta_is_timed_from_the_truth_or_the_ekf(cli, runs, tmp_path):
    log, summary = runs["fast"]
    truth, ekf = tmp_path / "truth.mcap", tmp_path / "ekf.mcap"
    _without(log, truth, {"/lap", "/lap/delta"})
    _without(log, ekf, {"/lap", "/lap/delta", "/sim/truth"})
    for older, within_s in ((truth, 0.1), (ekf, 0.3)):  # truth every 5th tick; the EKF's pose, not the truth
        r = cli("laps", older, "--json")
        assert r.code == ExitStatus.OK, r.err
        got = [lap["lap_time_s"] for lap in r.json()["runs"][0]["laps"]]
        # the run ended on the tick its last lap ended: a pose every 5th tick may stop short of the line
        assert len(summary["lap_times_s"]) - 1 <= len(got) <= len(summary["lap_times_s"])
        assert got == pytest.approx(summary["lap_times_s"][: len(got)], abs=within_s)


def test_two_runs_level_on_their_best_laps_are_said_to_be_level():
    from av4ev_cli.analysis.report import comparison_lines

    cmp = {"fastest": "/x/a.mcap", "best_lap_time_s": 81.56,
           "others": [{"source": "/x/b.mcap", "slower_by_s": 0.0, "sector_differences_s": [0.0, 0.02, -0.02]},
                      {"source": "/x/c.mcap", "slower_by_s": 0.412, "sector_differences_s": None}]}
    assert comparison_lines(cmp) == [
        "a.mcap and b.mcap are level (best laps); sectors S1 +0.00 s, S2 +0.02 s, S3 -0.02 s",
        "a.mcap is faster than c.mcap by 0.412 s (best laps)"]


def test_a_topic_for_a_capture_without_topics_is_refused(cli, tmp_path):
    rec = tmp_path / "person.nmea"
    t, lat, lon, _ = _lap_fixes(tmp_path, 4.0, 1.2)
    write_nmea(rec, t, lat, lon, 4.0)
    r = cli("laps", rec, "--track", "purdue-gp", "--topic", "/navsatfix")
    assert r.code == ExitStatus.USAGE and "--topic" in r.err and len(r.err.strip().splitlines()) == 1, r.err
    r = cli("laps", rec, "--track", "purdue-gp", "--topic", "imu=/imu/data")
    assert r.code == ExitStatus.USAGE and "reads gnss" in r.err, r.err
