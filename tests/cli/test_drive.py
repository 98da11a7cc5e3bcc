"""``av4ev drive`` on the simulator (short runs) and ``av4ev log info``: summary, log, faults, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.cli.app import main  # noqa: F401 - the CLI under test (via the cli fixture)
from av4ev_cli.errors import ExitStatus


def _typed(path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _msg, dec in r.iter_decoded_messages(topics=["/gnss/fix", "/ekf/pose", "/tf", "/scene",
                                                                "/perception/scan", "/camera/image/compressed"]):
            out.setdefault(ch.topic, []).append(dec)
        for _, ch, msg in r.iter_messages(topics=["/sim/truth", "/drive/command", "/drive/watchdog"]):
            out.setdefault(ch.topic, []).append(json.loads(msg.data))
        meta = {m.name: dict(m.metadata) for m in r.iter_metadata()}
        att = [a.name for a in r.iter_attachments()]
    return out, meta, att


def test_pursuit_summary_and_log(cli, tmp_path):
    log = tmp_path / "p.mcap"
    r = cli("drive", "--mode", "pursuit", "--duration", "6", "--log", log, "--seed", "2", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    for key in ("mode", "backend", "laps_completed", "lap_times_s", "off_track_events", "max_cross_track_error_m",
                "rms_cross_track_error_m", "stops", "sim_speed_factor", "loop_latency_p99_ms", "log_path",
                "footprint_m", "sector_times_s"):
        assert key in s
    assert (s["mode"], s["backend"], s["stops"], s["off_track_events"]) == ("pursuit", "sim", [], 0)
    assert s["footprint_m"]["rear_overhang_m"] > 0
    assert s["rms_cross_track_error_m"] < 0.15  # the first straight
    assert s["sim_time_s"] == pytest.approx(6.0)
    assert s["log_path"] == str(log)
    msgs, meta, att = _typed(log)
    assert len(msgs["/gnss/fix"]) == 61 and 40.43 < msgs["/gnss/fix"][5].latitude < 40.45
    assert len(msgs["/ekf/pose"]) == len(msgs["/tf"]) == 301
    assert msgs["/tf"][0].child_frame_id == "base_link"
    assert msgs["/scene"][0].entities[0].lines  # edges and race line
    assert msgs["/sim/truth"][-1]["speed_mps"] > 4.0
    assert meta["av4ev"]["seed"] == "2" and meta["av4ev"]["mode"] == "pursuit"
    assert json.loads(meta["av4ev"]["config_json"])["pursuit"]["kp"] == 2.0
    assert {"track/purdue-gp.yaml", "vehicle/av4ev-gokart.yaml", "calibration/oakd-bev.yaml"} <= set(att)
    again = cli("drive", "--mode", "pursuit", "--duration", "6", "--log", log, "--seed", "2", "--json")
    assert again.code == ExitStatus.USAGE and "exists" in again.err  # never clobbered without --force
    info = cli("log", "info", log, "--json")
    assert info.code == ExitStatus.OK
    i = info.json()
    assert i["complete"] and not i["recovered"] and i["duration_s"] == pytest.approx(6.0, abs=0.05)
    topics = {c["topic"]: c for c in i["channels"]}
    assert topics["/gnss/fix"]["schema"] == "foxglove.LocationFix" and topics["/gnss/fix"]["messages"] == 61
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[: log.stat().st_size - 2000])
    c = cli("log", "info", cut, "--json").json()
    assert c["recovered"] and not c["complete"]
    bad = tmp_path / "x.mcap"
    bad.write_text("hello")
    assert cli("log", "info", bad).code == ExitStatus.USAGE


def test_gnss_dropout_stops_within_half_a_second_and_drives_on(cli, tmp_path):
    log = tmp_path / "d.mcap"
    r = cli("drive", "--mode", "pursuit", "--duration", "9", "--sim-fault", "gnss-dropout@4:2", "--log", log,
            "--json")
    assert r.code == ExitStatus.OK, r.err
    stops = r.json()["stops"]
    assert len(stops) == 1 and stops[0]["reason"] == "gnss-stale"
    # the last fix is at 3.9 s, stale from 4.4 s: the stop goes out within 0.5 s of that
    assert 4.4 <= stops[0]["t_s"] <= 4.9
    msgs, _, _ = _typed(log)
    cmds = msgs["/drive/command"]
    stop_cmds = [c for c in cmds if 4.4 <= c["t_s"] < 6.0]
    assert stop_cmds and all(c["speed_mps"] == 0.0 for c in stop_cmds)
    held = {c["steer_deg"] for c in stop_cmds}
    assert len(held) == 1  # steering held
    assert any(c["speed_mps"] > 0 for c in cmds if c["t_s"] > 7.2)  # fresh for 1 s: drives on
    assert [w["event"] for w in msgs["/drive/watchdog"]] == ["stop", "resume", "exit"]


def test_reactive_short_run_and_camera_freeze(cli, tmp_path):
    r = cli("drive", "--mode", "reactive", "--duration", "3", "--log", tmp_path / "r.mcap", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["mode"] == "reactive" and s["off_track_events"] == 0 and s["stops"] == []
    msgs, _, _ = _typed(tmp_path / "r.mcap")
    assert 89 <= len(msgs["/perception/scan"]) <= 92 and len(msgs["/perception/scan"][0].ranges) == 361
    assert 5 <= len(msgs["/camera/image/compressed"]) <= 8  # decimated to 2 Hz
    assert msgs["/camera/image/compressed"][0].format == "jpeg"
    f = cli("drive", "--mode", "reactive", "--duration", "3", "--sim-fault", "camera-freeze@1:1", "--log",
            tmp_path / "f.mcap", "--json")
    stops = f.json()["stops"]
    assert stops and stops[0]["reason"] == "camera-stale" and 1.2 < stops[0]["t_s"] <= 1.5


def test_plot_and_max_speed(cli, tmp_path):
    png = tmp_path / "run.png"
    r = cli("drive", "--mode", "pursuit", "--duration", "5", "--max-speed", "2", "--plot", png,
            "--log", tmp_path / "a.mcap", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    msgs, _, _ = _typed(tmp_path / "a.mcap")
    assert max(c["speed_mps"] for c in msgs["/drive/command"]) <= 2.0
    assert max(t["speed_mps"] for t in msgs["/sim/truth"]) <= 2.1


def test_plot_format_is_the_suffix_and_a_wrong_one_is_refused_before_the_run(cli, tmp_path):
    svg = tmp_path / "run.svg"
    r = cli("drive", "--mode", "pursuit", "--duration", "2", "--plot", svg, "--log", tmp_path / "a.mcap")
    assert r.code == ExitStatus.OK, r.err
    assert b"<svg" in svg.read_bytes()[:500]
    bad = cli("drive", "--mode", "pursuit", "--duration", "2", "--plot", tmp_path / "run.jpg", "--log",
              tmp_path / "b.mcap")
    assert bad.code == ExitStatus.USAGE and ".png, .svg or .pdf" in bad.err and "--plot" in bad.err
    assert len(bad.err.strip().splitlines()) == 1 and not (tmp_path / "b.mcap").exists()


@pytest.mark.parametrize("args, where", [
    (["--mode", "fast"], "--mode"),
    (["--mode", "pursuit", "--backend", "kart"], "--backend"),
    (["--mode", "pursuit", "--input", "x.mcap"], "--input"),
    (["--mode", "pursuit", "--sim-fault", "gnss-dropout@x"], "--sim-fault"),
    (["--mode", "pursuit", "--max-speed", "-1"], "--max-speed"),
    (["--mode", "pursuit", "--raceline", "missing.csv"], "missing.csv"),
    (["--mode", "pursuit", "--track", "nowhere"], "nowhere"),
])
def test_bad_input_is_one_line_exit_2(cli, args, where):
    r = cli("drive", *args, "--duration", "1")
    assert r.code == ExitStatus.USAGE
    assert where in r.err and "Traceback" not in r.err
    assert len([ln for ln in r.err.splitlines() if ln.strip()]) == 1


def test_config_file_is_used(cli, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("max_speed_mps: 1.5\n")
    r = cli("drive", "--mode", "pursuit", "--duration", "3", "--config", cfg, "--log", tmp_path / "c.mcap", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["max_speed_mps"] == 1.5
    cfg.write_text("pursuit: {kq: 1}\n")
    bad = cli("drive", "--mode", "pursuit", "--duration", "3", "--config", cfg)
    assert bad.code == ExitStatus.USAGE and "pursuit.kq" in bad.err


def test_foxglove_live_server_serves_the_channels(tmp_path):
    """A WebSocket client (subprotocol foxglove.sdk.v1) subscribes to /drive/command and receives messages."""
    import asyncio
    import socket
    import threading

    import websockets
    from conftest import run_cli

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    result: dict = {}
    th = threading.Thread(target=lambda: result.setdefault("r", run_cli(
        ["drive", "--mode", "pursuit", "--duration", "2.5", "--realtime", "--foxglove", f"127.0.0.1:{port}",
         "--log", str(tmp_path / "live.mcap"), "--json"], cwd=tmp_path)))
    th.start()

    async def client() -> list[bytes]:
        for _ in range(100):
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"])
                break
            except OSError:
                await asyncio.sleep(0.05)
        else:
            raise AssertionError("server did not come up")
        got: list[bytes] = []
        async with ws:
            while len(got) < 3:
                m = await asyncio.wait_for(ws.recv(), 5)
                if isinstance(m, str):
                    d = json.loads(m)
                    if d.get("op") == "advertise":
                        ids = {c["topic"]: c["id"] for c in d["channels"]}
                        assert {"/gnss/fix", "/ekf/pose", "/scene", "/tf"} <= set(ids)
                        await ws.send(json.dumps({"op": "subscribe",
                                                  "subscriptions": [{"id": 7, "channelId": ids["/drive/command"]}]}))
                else:
                    got.append(bytes(m))
        return got

    try:
        got = asyncio.run(client())
    finally:
        th.join(30)
    assert result["r"].code == ExitStatus.OK, result["r"].err
    for m in got:  # opcode 1 (message data), subscription id 7, then the JSON payload
        assert m[0] == 1 and int.from_bytes(m[1:5], "little") == 7
        assert "speed_mps" in json.loads(m[13:])


def test_foxglove_bad_address(cli):
    r = cli("drive", "--mode", "pursuit", "--foxglove", "host:port")
    assert r.code == ExitStatus.USAGE and "--foxglove" in r.err


def _commands(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/command"])]


@pytest.mark.parametrize("mode, secs", [("pursuit", "4"), ("reactive", "1")])
def test_replay_of_a_raw_log_recomputes_the_same_commands(cli, tmp_path, mode, secs):
    raw, again = tmp_path / "raw.mcap", tmp_path / "again.mcap"
    r = cli("drive", "--mode", mode, "--duration", secs, "--log-raw", "--log", raw, "--seed", "5", "--json")
    assert r.code == ExitStatus.OK, r.err
    p = cli("drive", "--mode", mode, "--backend", "replay", "--input", raw, "--log", again, "--json")
    assert p.code == ExitStatus.OK, p.err
    s = p.json()
    assert s["backend"] == "replay" and s["ended"] == "end-of-log"
    a, b = _commands(raw), _commands(again)
    assert len(a) == len(b) > 20
    assert a == b  # the EKF, perception and the controllers saw exactly the same inputs
    info = cli("log", "info", again, "--json").json()
    assert info["metadata"]["av4ev"]["replay_of"] == str(raw)


def test_replay_needs_a_raw_log(cli, tmp_path):
    assert cli("drive", "--mode", "pursuit", "--backend", "replay").code == ExitStatus.USAGE
    plain = tmp_path / "plain.mcap"
    assert cli("drive", "--mode", "pursuit", "--duration", "1", "--log", plain).code == ExitStatus.OK
    r = cli("drive", "--mode", "pursuit", "--backend", "replay", "--input", plain, "--log", tmp_path / "x.mcap")
    assert r.code == ExitStatus.USAGE and "--log-raw" in r.err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 50)
    r = cli("drive", "--mode", "pursuit", "--backend", "replay", "--input", junk, "--log", tmp_path / "y.mcap")
    assert r.code == ExitStatus.USAGE and "Traceback" not in r.err


def test_heading_fault_ends_at_the_geofence(cli, tmp_path):
    """A 1 rad IMU heading error steers the kart off the track; the geofence stops it for good."""
    r = cli("drive", "--mode", "pursuit", "--duration", "30", "--sim-fault", "imu-bias@2:1.0",
            "--log", tmp_path / "g.mcap", "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["stops"][0]["reason"] == "geofence" and s["ended"] == "geofence"
    assert s["off_track_events"] >= 1 and s["sim_time_s"] < 30


def test_kill_9_loses_about_a_second_of_log(tmp_path):
    """Chunks are flushed every wall second: a killed run's log reads back to its last chunk."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from conftest import REPO

    log = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "drive", "--mode", "pursuit", "--realtime",
                          "--duration", "30", "--log", str(log), "--json"], env=env, cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 150_000):
            time.sleep(0.05)  # the attachments are written first (~110 kB)
        time.sleep(2.5)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    from conftest import run_cli

    r = run_cli(["log", "info", str(log), "--json"])
    assert r.code == ExitStatus.OK, r.err
    i = r.json()
    assert i["recovered"] and not i["complete"]
    assert i["duration_s"] >= 1.0  # of about 2.5 s driven, at most about a second is lost
    assert {c["topic"] for c in i["channels"] if c["messages"]} >= {"/gnss/fix", "/ekf/pose", "/drive/command"}


def test_space_bar_stops_at_once(tmp_path):
    """On a terminal (a pty here), the space bar ends the run with an operator stop."""
    import os
    import pty
    import subprocess
    import sys
    import time

    from conftest import REPO

    master, slave = pty.openpty()
    log = tmp_path / "space.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO), "COLUMNS": "100"}
    p = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "drive", "--mode", "pursuit", "--realtime",
                          "--duration", "30", "--log", str(log)], env=env, cwd=tmp_path, stdin=slave, stdout=slave,
                         stderr=slave, close_fds=True)
    os.close(slave)
    out = b""
    try:
        deadline = time.monotonic() + 25
        while time.monotonic() < deadline and b"speed" not in out:  # the live view is up
            try:
                out += os.read(master, 4096)
            except OSError:
                break
        time.sleep(1.0)
        os.write(master, b" ")
        code = p.wait(15)
        while True:  # the rest of the output, up to EIO once the child has gone
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        os.close(master)
    assert code == ExitStatus.OK
    assert b"operator at" in out  # the summary names the stop
    from conftest import run_cli

    with open(log, "rb") as f:
        from mcap.reader import make_reader

        cmds = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/command"])]
    assert cmds[-1]["t_s"] < 20  # ended long before --duration
    info = run_cli(["log", "info", str(log), "--json"]).json()
    assert info["complete"]


def test_default_log_names_do_not_collide(cli, tmp_path):
    a = cli("drive", "--mode", "pursuit", "--duration", "0.5", "--json")
    b = cli("drive", "--mode", "pursuit", "--duration", "0.5", "--json")
    assert a.code == b.code == ExitStatus.OK, a.err + b.err
    pa, pb = Path(a.json()["log_path"]), Path(b.json()["log_path"])
    assert pa != pb and pa.parent == pb.parent == tmp_path / "runs" and pa.is_file() and pb.is_file()


def test_sigterm_stops_and_closes_the_log(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    from conftest import REPO, run_cli

    log = tmp_path / "term.mcap"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "drive", "--mode", "pursuit", "--realtime",
                          "--duration", "30", "--log", str(log)], env=env, cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 150_000):
            time.sleep(0.05)
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        code = p.wait(15)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
    assert code == ExitStatus.SIGTERM
    i = run_cli(["log", "info", str(log), "--json"]).json()
    assert i["complete"]  # closed cleanly, after the stops went out
    from mcap.reader import make_reader

    with open(log, "rb") as f:
        events = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/drive/watchdog"])]
    assert events[-1]["event"] == "exit" and events[-1]["stops_sent"] == 5


def _centre_csv(path: Path, reverse: bool = False, shift_m: float = 0.0) -> Path:
    from conftest import REPO

    from av4ev_cli.track import load_track

    xy = load_track(REPO / "tracks" / "purdue-gp.yaml").xy_m
    if reverse:
        xy = np.concatenate([xy[:1], xy[:0:-1]])
    path.write_text("".join(f"{x + shift_m:.4f},{y:.4f},4.0\n" for x, y in xy))
    return path


@pytest.mark.parametrize("what, reverse, shift_m, words", [
    ("reversed", True, 0.0, "against the track's direction"),
    ("moved", False, 1e6, "m outside"),
])
def test_a_race_line_that_does_not_fit_the_track_is_refused(cli, tmp_path, what, reverse, shift_m, words):
    """Issue 22 item 18: a reversed line gave sectors that did not add up, a moved one a geofence stop at t = 0."""
    line = _centre_csv(tmp_path / f"{what}.csv", reverse, shift_m)
    r = cli("drive", "--mode", "pursuit", "--duration", "2", "--raceline", line, "--log", tmp_path / "x.mcap")
    assert r.code == ExitStatus.USAGE and words in r.err and f"{what}.csv" in r.err
    assert len(r.err.strip().splitlines()) == 1 and not (tmp_path / "x.mcap").exists()
    fits = cli("drive", "--mode", "pursuit", "--duration", "2", "--raceline", _centre_csv(tmp_path / "c.csv"),
               "--log", tmp_path / "c.mcap", "--json")
    assert fits.code == ExitStatus.OK and fits.json()["raceline_source"].endswith("c.csv")


@pytest.mark.parametrize("config, words", [
    ("ftg: {min_gap_rays: 100000}", "ftg.min_gap_rays: must be <= 361"),
    ("sim: {camera_latency_s: 1.0e6}", "sim.camera_latency_s: must be < safety.camera_max_age_s (0.3 s"),
    ("sim: {camera_latency_s: 0.2}\nsafety: {camera_max_age_s: 0.1}", "must be < safety.camera_max_age_s (0.1 s"),
])
def test_a_config_that_can_never_move_the_kart_is_refused(cli, tmp_path, config, words):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(config + "\n")
    r = cli("drive", "--mode", "reactive", "--duration", "1", "--config", cfg, "--log", tmp_path / "x.mcap")
    assert r.code == ExitStatus.USAGE and words in r.err and "never move" in r.err, r.err
    assert len(r.err.strip().splitlines()) == 1 and not (tmp_path / "x.mcap").exists()


def test_replay_refuses_a_mode_the_log_has_no_inputs_for(cli, tmp_path):
    """Reactive on a pursuit log (no camera frames) ran and never moved; now one line, exit 2."""
    raw = tmp_path / "raw.mcap"
    assert cli("drive", "--mode", "pursuit", "--duration", "1", "--log-raw", "--log", raw).code == ExitStatus.OK
    r = cli("drive", "--mode", "reactive", "--backend", "replay", "--input", raw, "--log", tmp_path / "again.mcap")
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1
    assert "a pursuit log with no camera frames" in r.err and "--mode pursuit" in r.err
    assert not (tmp_path / "again.mcap").exists()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _subscribe(url: str, subprotocol: str, topic: str, n: int) -> tuple[str | None, list[bytes]]:
    """A real websockets client: connect (retrying while the drive starts), subscribe to ``topic``, take ``n``
    messages; (the subprotocol agreed, the binary frames)."""
    import asyncio

    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    for _ in range(200):
        try:
            ws = await connect(url, subprotocols=[subprotocol], max_size=None)
            break
        except (OSError, InvalidStatus):
            await asyncio.sleep(0.05)
    else:
        raise AssertionError(f"{url} did not come up")
    got: list[bytes] = []
    async with ws:
        while len(got) < n:
            m = await asyncio.wait_for(ws.recv(), 5)
            if isinstance(m, str):
                d = json.loads(m)
                if d.get("op") == "advertise":
                    ids = {c["topic"]: c["id"] for c in d["channels"]}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 3, "channelId": ids[topic]}]}))
            else:
                got.append(bytes(m))
    return ws.subprotocol, got


def _live_drive(tmp_path: Path, *live: str):
    import threading

    from conftest import run_cli

    result: dict = {}
    th = threading.Thread(target=lambda: result.setdefault("r", run_cli(
        ["drive", "--mode", "pursuit", "--duration", "3", "--realtime", *live, "--log", str(tmp_path / "live.mcap"),
         "--json"], cwd=tmp_path)))
    th.start()
    return th, result


def test_an_older_viewer_connects_through_the_legacy_relay(tmp_path):
    """foxglove.websocket.v1 (Foxglove Studio 1.x, Lichtblick before December 2025): the SDK server answers HTTP 400,
    --foxglove-legacy relays it, frame for frame, to the same server."""
    import asyncio

    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    sdk_port, relay_port = _free_port(), _free_port()
    th, result = _live_drive(tmp_path, "--foxglove", f"127.0.0.1:{sdk_port}", "--foxglove-legacy",
                             f"127.0.0.1:{relay_port}")

    async def both() -> tuple[tuple[str | None, list[bytes]], int]:
        agreed = await _subscribe(f"ws://127.0.0.1:{relay_port}", "foxglove.websocket.v1", "/drive/command", 3)
        try:
            await connect(f"ws://127.0.0.1:{sdk_port}", subprotocols=["foxglove.websocket.v1"])
        except InvalidStatus as exc:
            return agreed, exc.response.status_code
        return agreed, 101

    try:
        (subprotocol, frames), direct_status = asyncio.run(both())
    finally:
        th.join(30)
    assert result["r"].code == ExitStatus.OK, result["r"].err
    assert direct_status == 400  # the SDK server refuses the older name itself
    assert subprotocol == "foxglove.websocket.v1" and len(frames) == 3
    for m in frames:  # opcode 1 (message data), subscription id 3, log time, the JSON payload: as the SDK sent it
        assert m[0] == 1 and int.from_bytes(m[1:5], "little") == 3
        assert set(json.loads(m[13:])) == {"t_s", "steer_deg", "speed_mps", "stopped"}
    assert "older viewers (foxglove.websocket.v1): open ws://127.0.0.1:" in result["r"].err


def test_the_legacy_relay_alone_starts_the_live_server_itself(tmp_path):
    import asyncio

    relay_port = _free_port()
    th, result = _live_drive(tmp_path, "--foxglove-legacy", str(relay_port))
    try:
        subprotocol, frames = asyncio.run(_subscribe(f"ws://127.0.0.1:{relay_port}", "foxglove.websocket.v1",
                                                     "/ekf/pose", 2))
    finally:
        th.join(30)
    assert result["r"].code == ExitStatus.OK, result["r"].err
    assert subprotocol == "foxglove.websocket.v1" and len(frames) == 2 and all(m[0] == 1 for m in frames)
    assert "Foxglove: open" not in result["r"].err  # only the relay's address is given
