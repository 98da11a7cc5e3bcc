"""can-monitor and emulate as commands: two processes over a pty, in-process virtual bus, replays, bad input."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import can
import pytest

from av4ev_cli.errors import ExitStatus
from av4ev_cli.links.can_bus import open_writer
from av4ev_cli.links.dbc import SHIPPED_DBC, load_dbc

REPO = Path(__file__).resolve().parents[2]


def _env():
    return dict(os.environ, PYTHONPATH=str(REPO), AV4EV_CONFIG_DIR="/nonexistent-av4ev-config")


def test_two_processes_emulate_and_check_over_slcan(tmp_path):
    link = tmp_path / "slcan"
    emu = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "emulate", "--json", "--slcan-link", str(link),
                            "--duration", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        ready = json.loads(emu.stdout.readline())
        assert ready["slcan_port"].startswith("/dev/pts/") and ready["mcs_port"].startswith("/dev/pts/")
        assert os.readlink(link) == ready["slcan_port"]
        mon = subprocess.run([sys.executable, "-m", "av4ev_cli", "can-monitor", "--interface", "slcan", "--channel",
                              str(link), "--check", "--json", "--duration", "1.4"], capture_output=True, text=True, env=_env(), timeout=30)
        assert mon.returncode == ExitStatus.OK, mon.stderr + mon.stdout
        j = json.loads(mon.stdout)
        assert j["check"] == {"ok": True, "problems": []}
        rates = {m["id"]: m["rate_hz"] for m in j["messages"]}
        assert abs(rates[0x100] - 20) < 6 and all(abs(rates[i] - 5) < 1.5 for i in range(0x101, 0x105))
        assert j["dropped"] == 0 and j["bus_load_pct"] > 0
    finally:
        emu.send_signal(signal.SIGTERM)
        out, err = emu.communicate(timeout=10)
    assert emu.returncode == ExitStatus.SIGTERM, err
    assert not link.exists() and not link.is_symlink()  # the link is removed on the way out


def test_check_names_a_silent_node_and_counts_error_frames(cli, kart):
    emu = kart(silence=frozenset({0x102}), error_frames_hz=40.0)
    r = cli("can-monitor", "--interface", "virtual", "--channel", emu.channel, "--check", "--json", "--duration", "1.2")
    assert r.code == ExitStatus.FAILED, r.err
    j = r.json()
    assert j["check"]["ok"] is False
    assert len(j["check"]["problems"]) == 1 and "EBS: 0x102 EBS_Feedback silent" in j["check"]["problems"][0]
    assert sum(j["error_frames"].values()) >= 30
    assert set(j["error_frames"]) <= {"ack", "protocol", "error_passive", "bus_off"}
    ebs = next(m for m in j["messages"] if m["id"] == 0x102)
    assert ebs["count"] == 0 and ebs["stale"] is True


def test_full_load_every_frame_counted(cli):
    """1 Mbit/s frame rates: 12,600 4-byte frames in one second, every one counted."""
    channel = f"full-load-{os.getpid()}"
    n = 12600
    sender = can.Bus(interface="virtual", channel=channel)
    result = {}

    def monitor():
        result["r"] = cli("can-monitor", "--interface", "virtual", "--channel", channel, "--bitrate", "1000000",
                          "--duration", "2.0", "--json")

    th = threading.Thread(target=monitor)
    th.start()
    time.sleep(0.4)
    t0 = time.monotonic()
    for i in range(n):
        sender.send(can.Message(arbitration_id=0x100 + i % 7, is_extended_id=False, data=bytes([i % 110, 0, 0, 1])))
        if i % 126 == 125:  # 126 frames per 10 ms
            delay = t0 + (i + 1) / n - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    th.join(10)
    sender.shutdown()
    r = result["r"]
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["frames"] == n and j["dropped"] == 0
    counts = {m["id"]: m["count"] for m in j["messages"]}
    assert counts[0x105] == n // 7 and counts[0x106] == n // 7  # unknown IDs are counted, never dropped
    assert sum(counts.values()) == n


def _mixed_frames():
    out = []
    t = 50.0
    for i in range(200):
        out.append(can.Message(timestamp=t + i * 0.01, arbitration_id=0x100 + i % 5, is_extended_id=False,
                               data=bytes([55 + i % 10, 0, 0, 1])))
    out += [can.Message(timestamp=t + 2.1, arbitration_id=0x101, is_extended_id=False, data=b""),  # DLC 0
            can.Message(timestamp=t + 2.2, arbitration_id=0x103, is_extended_id=False, data=bytes(8)),  # DLC 8
            can.Message(timestamp=t + 2.3, arbitration_id=0x321, is_extended_id=False, data=bytes([1, 2])),
            can.Message(timestamp=t + 2.4, arbitration_id=0x1234567, is_extended_id=True, data=bytes([9]))]
    return out


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log", ".trc", ".csv", ".mcap"])
def test_replay_of_every_format_with_malformed_frames(cli, tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    w = open_writer(path, load_dbc())
    for m in _mixed_frames():
        w.on_message_received(m)
    w.stop()
    r = cli("can-monitor", "--replay", path, "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["frames"] == 204 and j["malformed"] == 2
    by = {(m["id"], m["extended"]): m for m in j["messages"]}
    assert by[(0x101, False)]["count"] == 41 and by[(0x101, False)]["malformed"] == 1
    assert by[(0x101, False)]["last"] is not None  # the last well-formed frame
    assert by[(0x103, False)]["raw"] == "00" * 8
    assert by[(0x321, False)]["raw"] == "0102" and by[(0x321, False)]["name"] is None
    assert by[(0x1234567, True)]["count"] == 1
    assert by[(0x100, False)]["rate_hz"] == pytest.approx(39 / 2.4, rel=0.02)  # 40 frames, then 0.45 s of others


def test_replay_check_and_log_to_mcap_then_replay_that(cli, tmp_path):
    src = tmp_path / "a.blf"
    w = open_writer(src)
    for m in _mixed_frames()[:200]:
        w.on_message_received(m)
    w.stop()
    out = tmp_path / "copy.mcap"
    r = cli("can-monitor", "--replay", src, "--log", out, "--check", "--json")
    j = r.json()
    assert j["check"]["ok"] is False  # 20 Hz of every ID is far from 5 Hz for the feedback IDs
    assert r.code == ExitStatus.FAILED
    r2 = cli("can-monitor", "--replay", out, "--json")
    assert r2.code == ExitStatus.OK and r2.json()["frames"] == 200
    assert cli("can-monitor", "--replay", src, "--log", out).code == ExitStatus.USAGE  # never clobbered without --force
    assert cli("can-monitor", "--replay", src, "--log", out, "--force", "--json").code == ExitStatus.OK


def test_garbage_on_the_slcan_line_never_crashes(cli):
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    stop = threading.Event()

    def device():
        junk = [b"tXYZ4000000\r", b"t10\r", b"\xff\xfe\xfd\r", b"t1014\r", b"t101412\r", b"hello\r"]
        i = 0
        while not stop.is_set():
            with contextlib.suppress(BlockingIOError):
                os.read(master, 1024)  # whatever the monitor sends
            os.write(master, b"t101414000000\r" + junk[i % len(junk)])
            i += 1
            time.sleep(0.01)

    os.set_blocking(master, False)
    th = threading.Thread(target=device, daemon=True)
    th.start()
    try:
        r = cli("can-monitor", "--interface", "slcan", "--channel", path, "--duration", "1", "--json")
    finally:
        stop.set()
        th.join(2)
        os.close(master)
        os.close(slave)
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    tb = next(m for m in j["messages"] if m["id"] == 0x101)
    assert tb["count"] >= 30 and tb["last"] == {"Speed": 2.0}
    assert j["dropped"] >= 5 or j["malformed"] >= 5


def test_other_teams_dbc(cli, tmp_path):
    other = tmp_path / "team.dbc"
    other.write_text(SHIPPED_DBC.read_text().replace("BO_ 258 EBS_Feedback", "BO_ 512 BrakeStatus")
                     .replace("BO_ 258 200", "BO_ 512 100").replace("CM_ SG_ 258", "CM_ SG_ 512"))
    log = tmp_path / "x.log"
    w = open_writer(log)
    for i in range(30):
        w.on_message_received(can.Message(timestamp=i * 0.1, arbitration_id=0x200, is_extended_id=False,
                                          data=bytes([99, 0, 0, 0])))
    w.stop()
    j = cli("can-monitor", "--replay", log, "--dbc", other, "--json").json()
    m = next(m for m in j["messages"] if m["id"] == 0x200)
    assert m["name"] == "BrakeStatus" and m["last"] == {"BrakePressure": 99} and m["expected_hz"] == 10.0


@pytest.mark.parametrize(("args", "needle"), [
    ([], "give a bus"),
    (["--interface", "virtual", "--replay", "x.blf"], "give a bus"),
    (["--replay", "missing.blf"], "file not found"),
    (["--replay", "x.txt"], "unknown log format"),
    (["--interface", "nonsense"], "--interface: expected one of"),
    (["--interface", "socketcan", "--channel", "can0", "--sample-point", "60"], "ip link set can0"),
    (["--interface", "slcan", "--channel", "/nonexistent/tty"], "--channel: cannot open"),
    (["--interface", "virtual", "--bitrate", "0"], "--bitrate"),
    (["--interface", "virtual", "--dbc", "missing.dbc"], "--dbc missing.dbc: file not found"),
    (["--interface", "virtual", "--log", "out.xyz"], "unknown log format"),
    (["--interface", "virtual", "--realtime"], "--realtime goes with --replay"),
])
def test_bad_input_is_one_line_and_exit_2(cli, tmp_path, args, needle):
    r = cli("can-monitor", *args)
    assert r.code == ExitStatus.USAGE, r.err
    assert needle in r.err and "Traceback" not in r.err


def test_not_a_log_file(cli, tmp_path):
    p = tmp_path / "bad.asc"
    p.write_bytes(bytes(range(256)) * 4)
    r = cli("can-monitor", "--replay", p, "--json")
    assert r.code in (ExitStatus.OK, ExitStatus.USAGE) and "Traceback" not in r.err
    p2 = tmp_path / "bad.mcap"
    p2.write_text("nope")
    assert cli("can-monitor", "--replay", p2).code == ExitStatus.USAGE


def test_emulate_bad_options(cli, tmp_path):
    assert cli("emulate", "--corrupt-serial", "2").code == ExitStatus.USAGE
    assert cli("emulate", "--silence", "0x999").code == ExitStatus.USAGE
    assert cli("emulate", "--silence", "NoSuchMessage").code == ExitStatus.USAGE
    existing = tmp_path / "taken"
    existing.write_text("mine")
    r = cli("emulate", "--mcs-link", existing, "--duration", "0.1")
    assert r.code == ExitStatus.USAGE and existing.read_text() == "mine"


# --- can-selftest against the emulator ---------------------------------------------------------


def test_selftest_serial_path_passes_and_ends_in_neutral(cli, kart):
    emu = kart()
    r = cli("can-selftest", "--port", emu.mcs_port, "--interface", "virtual", "--channel", emu.channel, "--yes",
            "--hold", "0.5", "--json")
    assert r.code == ExitStatus.OK, r.err + r.out
    j = r.json()
    res = {s["name"]: s["result"] for s in j["subsystems"]}
    assert res == {"mcs-serial": "pass", "steering": "pass", "throttle": "skipped", "brake": "skipped",
                   "feedback": "pass"}
    assert "--direct" in next(s["detail"] for s in j["subsystems"] if s["name"] == "brake")
    assert emu.command.steer_deg == 0.0 and emu.command.speed_mps == 0.0  # neutral


def test_selftest_direct_refuses_with_the_mcs_on_the_bus(cli, kart):
    emu = kart()
    r = cli("can-selftest", "--direct", "--interface", "virtual", "--channel", emu.channel, "--yes", "--hold", "0.3")
    assert r.code == ExitStatus.FAILED and "another node sends 0x100" in r.err
    assert emu.slcan is not None


def test_selftest_direct_on_a_bench_without_the_mcs(cli, kart):
    emu = kart(silence=frozenset({0x100}))
    r = cli("can-selftest", "--direct", "--interface", "virtual", "--channel", emu.channel, "--yes", "--hold", "0.5",
            "--brake", "60", "--json")
    assert r.code == ExitStatus.OK, r.err + r.out
    res = {s["name"]: s["result"] for s in r.json()["subsystems"]}
    assert res == {"steering": "pass", "hand wheel": "pass", "brake": "pass", "throttle": "skipped", "feedback": "pass"}
    time.sleep(0.1)
    a = emu.actuators
    assert (a.steer_deg, a.throttle, a.brake_psi) == (0.0, 0.0, 60.0)  # neutral with the brake applied


def test_selftest_fails_a_dead_steering_node(cli, kart):
    emu = kart(silence=frozenset({0x103}))
    r = cli("can-selftest", "--port", emu.mcs_port, "--interface", "virtual", "--channel", emu.channel, "--yes",
            "--hold", "0.4", "--json")
    assert r.code == ExitStatus.FAILED
    res = {s["name"]: s for s in r.json()["subsystems"]}
    assert res["steering"]["result"] == "fail" and res["feedback"]["result"] == "fail"
    assert "0x103" in res["feedback"]["detail"]


def test_selftest_ctrl_c_still_ends_in_neutral(kart):
    from av4ev_cli.links.mcs_link import McsLink
    from av4ev_cli.links.selftest import SelftestConfig, run_serial

    emu = kart()
    mcs = McsLink(emu.mcs_port)
    steps = []

    def say(text):
        steps.append(text)
        if len(steps) == 3:  # during the sweep, at -20 deg
            raise KeyboardInterrupt

    try:
        with pytest.raises(KeyboardInterrupt):
            run_serial(mcs, None, SelftestConfig(hold_s=0.3), say)
    finally:
        mcs.close()
    time.sleep(0.05)
    assert emu.command.steer_deg == 0.0 and emu.command.speed_mps == 0.0


@pytest.mark.parametrize(("args", "needle"), [
    ([], "give --port"),
    (["--direct"], "needs a CAN adapter"),
    (["--direct", "--port", "/dev/null", "--interface", "virtual"], "takes no --port"),
    (["--port", "/nonexistent/tty", "--yes"], "--port: cannot open the serial port /nonexistent/tty: No such file or directory"),
    (["--port", "/dev/null", "--steer", "80", "--yes"], "--steer"),
    (["--port", "/dev/null"], "give --yes"),
])
def test_selftest_bad_input(cli, args, needle):
    r = cli("can-selftest", *args)
    assert r.code == ExitStatus.USAGE and needle in r.err, r.err


def test_selftest_direct_stops_when_the_mcs_comes_back(cli, kart):
    emu = kart(silence=frozenset({0x100}))
    timer = threading.Timer(1.0, lambda: setattr(emu.cfg, "silence", frozenset()))  # the MCS is plugged back in
    timer.start()
    r = cli("can-selftest", "--direct", "--interface", "virtual", "--channel", emu.channel, "--yes", "--hold", "0.5")
    timer.join()
    assert r.code == ExitStatus.FAILED and "started sending 0x100" in r.err


def test_an_unplugged_adapter_ends_the_monitor_with_exit_1(cli, monkeypatch):
    from av4ev_cli.links import can_monitor

    monkeypatch.setattr(can_monitor, "GIVE_UP_ERRORS", 10)
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)

    def device():
        for _ in range(30):
            with contextlib.suppress(OSError):
                os.write(master, b"t101414000000\r")
            time.sleep(0.01)
        os.close(master)  # unplugged: the monitor's side reads EIO from now on

    th = threading.Thread(target=device, daemon=True)
    th.start()
    r = cli("can-monitor", "--interface", "slcan", "--channel", path, "--duration", "8")
    th.join(2)
    assert r.code == ExitStatus.FAILED, r.err
    assert "keeps failing" in r.err and "Traceback" not in r.err


def test_selftest_serial_path_without_a_can_adapter_uses_the_mcs_info_lines(cli, kart):
    emu = kart()
    r = cli("can-selftest", "--port", emu.mcs_port, "--yes", "--hold", "0.5")
    assert r.code == ExitStatus.OK, r.err
    assert "pass    steering (MCS info)" in r.err and "skipped brake" in r.err
    assert "ended in neutral: steer 0, speed 0" in r.err


def test_selftest_asks_first_and_a_no_sends_nothing(cli, kart):
    emu = kart()
    r = cli("can-selftest", "--port", emu.mcs_port, "--hold", "0.2", stdin="no\n")
    assert r.code == ExitStatus.FAILED
    assert "on a stand" in r.err and "steering ±20 deg" in r.err
    time.sleep(0.1)
    assert emu.stats.commands == 0  # nothing went to the MCS


# --- --log on a full disk: the earlier file is kept until the new one is whole (issue 22, item 10) -------------

def _source_log(tmp_path: Path, n: int = 2000) -> Path:
    src = tmp_path / "src.blf"
    w = open_writer(src)
    for i in range(n):
        w.on_message_received(can.Message(timestamp=100.0 + i * 0.01, arbitration_id=0x100 + i % 5,
                                          is_extended_id=False, data=bytes([55 + i % 10, 0, 0, 1])))
    w.stop()
    return src


def _stray(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".partial." in p.name or p.name.startswith("."))


@pytest.mark.parametrize(("suffix", "where"), [(".asc", "write"), (".asc", "close"), (".mcap", "write"),
                                               (".blf", "close")])
def test_a_full_disk_keeps_the_earlier_log(cli, tmp_path, monkeypatch, suffix, where):
    import errno

    from av4ev_cli.log.mcap_log import McapLog

    src = _source_log(tmp_path)
    keep = tmp_path / f"keep{suffix}"
    keep.write_bytes(b"the earlier log, to be kept\n")
    before = keep.read_bytes()
    calls = {"n": 0}

    def full(*args, **kwargs):
        calls["n"] += 1
        if where == "close" or calls["n"] > 100:
            raise OSError(errno.ENOSPC, "No space left on device")

    target = {".asc": can.ASCWriter, ".mcap": McapLog, ".blf": can.BLFWriter}[suffix]
    name = {"write": {".asc": "log_event", ".mcap": "write"}.get(suffix), "close": {".mcap": "close"}.get(suffix, "stop")}
    original = getattr(target, name[where])

    def patched(self, *args, **kwargs):
        full()
        return original(self, *args, **kwargs)

    monkeypatch.setattr(target, name[where], patched)
    r = cli("can-monitor", "--replay", src, "--log", keep, "--force")
    assert r.code == ExitStatus.FAILED, r.err
    (line,) = r.err.strip().splitlines()
    assert line == f"error: could not write {keep}: No space left on device; stopped; the earlier {keep} was left as it was"
    assert keep.read_bytes() == before and _stray(tmp_path) == []


def _limited(limit_bytes: int):
    """preexec_fn: files larger than ``limit_bytes`` cannot be written (EFBIG), as on a full disk."""
    import resource

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return apply


@pytest.mark.parametrize("suffix", [".asc", ".log", ".mcap", ".blf"])
def test_a_real_write_failure_keeps_the_earlier_log(tmp_path, suffix):
    """The kernel refuses the writes past 20 kB (RLIMIT_FSIZE): python-can's and the MCAP writer's real errors."""
    src = _source_log(tmp_path, 8000)  # 8000 frames: far more than 20 kB in every format
    keep = tmp_path / f"keep{suffix}"
    keep.write_bytes(b"the earlier log\n" * 100)
    before = keep.read_bytes()
    p = subprocess.run([sys.executable, "-m", "av4ev_cli", "can-monitor", "--replay", str(src), "--log", str(keep),
                        "--force"], cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=60,
                       preexec_fn=_limited(20_000))
    assert p.returncode == ExitStatus.FAILED, p.stderr
    (line,) = p.stderr.strip().splitlines()
    assert line.startswith(f"error: could not write {keep}: File too large; stopped") and "left as it was" in line
    assert keep.read_bytes() == before and _stray(tmp_path) == []


def test_force_replaces_the_log_when_it_is_whole(cli, tmp_path):
    src = _source_log(tmp_path, 300)
    keep = tmp_path / "keep.asc"
    keep.write_text("earlier\n")
    keep.chmod(0o640)
    r = cli("can-monitor", "--replay", src, "--log", keep, "--force", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert (keep.stat().st_mode & 0o777) == 0o640 and _stray(tmp_path) == []
    assert cli("can-monitor", "--replay", keep, "--json").json()["frames"] == 300
    new = tmp_path / "new.log"  # a new file is written in place, as it goes
    assert cli("can-monitor", "--replay", src, "--log", new).code == ExitStatus.OK
    assert cli("can-monitor", "--replay", new, "--json").json()["frames"] == 300 and _stray(tmp_path) == []


def test_kill_9_while_replacing_leaves_the_earlier_log_and_the_new_one_beside(tmp_path):
    link = tmp_path / "slcan"
    emu = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "emulate", "--json", "--slcan-link", str(link),
                            "--duration", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    keep = tmp_path / "keep.asc"
    keep.write_text("earlier\n")
    try:
        json.loads(emu.stdout.readline())
        mon = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "can-monitor", "--interface", "slcan", "--channel",
                                str(link), "--log", str(keep), "--force"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, env=_env())
        time.sleep(3.0)  # a few syncs of the new log
        mon.kill()
        mon.wait(10)
    finally:
        emu.send_signal(signal.SIGTERM)
        emu.communicate(timeout=10)
    assert keep.read_text() == "earlier\n"
    (beside,) = [tmp_path / n for n in _stray(tmp_path)]
    assert beside.name.startswith("keep.") and beside.name.endswith(".partial.asc")
    assert sum(1 for _ in can.ASCReader(str(beside))) > 20  # what was synced before the kill is there


# --- replays of logs that are not whole (issue 22, item 15) ----------------------------------------------------

def test_replay_of_a_cut_log_warns_once_and_says_how_far(cli, tmp_path):
    src = _source_log(tmp_path, 3000)
    cut = tmp_path / "cut.blf"
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    r = cli("can-monitor", "--replay", cut, "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert 0 < j["frames"] < 3000 and j["replay_skipped"] == 0
    assert j["replay_stopped"].startswith("the log is cut short (") and f"first {j['frames']} frames" in j["replay_stopped"]
    assert r.err.strip() == f"warning: {j['replay_stopped']}"


def test_replay_counts_bad_lines_and_goes_on(cli, tmp_path):
    log = tmp_path / "run.log"
    w = can.Logger(str(log))
    for m in _mixed_frames()[:200]:
        w.on_message_received(m)
    w.stop()
    lines = log.read_text().splitlines(keepends=True)
    log.write_text("".join(lines[:100] + ["(51.xx) vcan0 10G#zz\n", "(51.2) vcan0 123456789#00\n"] + lines[100:]))
    r = cli("can-monitor", "--replay", log)
    assert r.code == ExitStatus.OK, r.err
    assert "frames 200 " in r.err and "unreadable lines 2 " in r.err
    assert "warning: 2 unreadable line(s) or frame(s) skipped (the first: line 101: could not convert" in r.err
    j = cli("can-monitor", "--replay", log, "--json").json()
    assert j["frames"] == 200 and j["replay_skipped"] == 2 and "replay_stopped" not in j


@pytest.mark.parametrize("text", ["hello world\n", ""])
@pytest.mark.parametrize("suffix", [".asc", ".log", ".trc", ".csv", ".blf", ".mcap"])
def test_replay_of_what_is_not_a_log_is_exit_2(cli, tmp_path, text, suffix):
    p = tmp_path / f"x{suffix}"
    p.write_text(text)
    r = cli("can-monitor", "--replay", p, "--log", tmp_path / "out.asc")
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1, r.err
    assert not (tmp_path / "out.asc").exists()  # refused before any output


@pytest.mark.parametrize("out", ["o.blf", "o.mcap", "o.asc", "o.trc"])
def test_replay_of_impossible_timestamps_and_ids(cli, tmp_path, out):
    log = tmp_path / "t.log"
    log.write_text("(-5.000000) vcan0 101#14000000\n(1.000000) vcan0 101#14000000\n(1e300) vcan0 101#14000000\n"
                   "(1.100000) vcan0 1234567890#01\n(1.200000) vcan0 101#15000000\n")
    r = cli("can-monitor", "--replay", log, "--log", tmp_path / out, "--realtime", "--json")
    assert r.code == ExitStatus.OK, r.err
    assert r.json()["frames"] == 2 and r.json()["replay_skipped"] == 3 and "unexpected" not in r.err
    assert cli("can-monitor", "--replay", tmp_path / out, "--json").json()["frames"] == 2


@pytest.mark.parametrize("command", [["can-monitor", "--interface", "virtual", "--duration", "0.1"],
                                     ["can-selftest", "--port", "/dev/null", "--yes"]])
def test_a_dbc_with_two_messages_on_one_id_is_exit_2(cli, tmp_path, command, capfd):
    lies = tmp_path / "lies.dbc"
    lies.write_text(SHIPPED_DBC.read_text().replace("BO_ 258 EBS_Feedback", "BO_ 257 EBS_Feedback"))
    r = cli(*command, "--dbc", lies)
    assert r.code == ExitStatus.USAGE, r.err
    assert r.err.strip() == f"error: --dbc {lies}: two messages on ID 0x101: TBWS_Feedback and EBS_Feedback; an ID " \
                            "has one message"
    assert "Overwriting" not in capfd.readouterr().err


# --- can-selftest: one device per option, a bounded hold, neutral said after a signal (issue 22, item 18) -------

def test_selftest_refuses_one_pty_for_port_and_channel(cli, kart):
    emu = kart()
    r = cli("can-selftest", "--port", emu.mcs_port, "--interface", "slcan", "--channel", emu.mcs_port, "--yes")
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1, r.err
    assert f"--channel {emu.mcs_port}: is the same device as --port {emu.mcs_port}" in r.err
    assert emu.stats.commands == 0  # refused before anything was opened


@pytest.mark.parametrize("hold", ["1e9", "61", "inf", "nan", "0"])
def test_selftest_hold_is_bounded(cli, kart, hold):
    emu = kart()
    r = cli("can-selftest", "--port", emu.mcs_port, "--yes", "--hold", hold)
    assert r.code == ExitStatus.USAGE and "--hold" in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert emu.stats.commands == 0


@pytest.mark.parametrize(("sig", "code", "said"), [(signal.SIGINT, ExitStatus.SIGINT, "interrupted"),
                                                   (signal.SIGTERM, ExitStatus.SIGTERM, "terminated")])
@pytest.mark.parametrize("path", ["serial", "direct"])
def test_a_signal_mid_test_still_ends_in_neutral_and_says_so(kart, sig, code, said, path):
    from conftest import sigint_default

    if path == "serial":
        emu = kart()
        args = ["--port", emu.mcs_port]
        neutral = "steer 0, speed 0 (no brake at standstill)"
    else:
        emu = kart(silence=frozenset({0x100}))  # a bench without the MCS; the laptop sends 0x100 over slcan
        args = ["--direct", "--interface", "slcan", "--channel", emu.slcan_port, "--brake", "40"]
        neutral = "steer 0, throttle 0, brake applied"
    p = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "can-selftest", *args, "--yes", "--hold", "1.0"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), preexec_fn=sigint_default)
    lines = []
    try:
        while True:  # the sweep has begun: the kart is steered away from neutral
            line = p.stderr.readline()
            assert line, "".join(lines)
            lines.append(line)
            if line.startswith("steer +20 deg"):
                break
        time.sleep(0.5)
        p.send_signal(sig)
        out, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    tail = err.strip().splitlines()
    assert p.returncode == code, "".join(lines) + err
    assert tail == [f"ended in neutral: {neutral}", said], err
    time.sleep(0.1)
    if path == "serial":
        assert (emu.command.steer_deg, emu.command.speed_mps) == (0.0, 0.0)
    else:
        assert (emu.actuators.steer_deg, emu.actuators.throttle, emu.actuators.brake_psi) == (0.0, 0.0, 40.0)


def test_selftest_port_lost_mid_test_is_one_line_of_ours(cli):
    """An MCS adapter pulled out during the sweep: pyserial's error becomes the test's one line, exit 1."""
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    os.set_blocking(master, False)

    def mcs():
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            with contextlib.suppress(OSError):
                os.write(master, b"steer 0.00 speed 0.00 type info")
                os.read(master, 4096)
            time.sleep(0.05)
        os.close(master)  # unplugged

    th = threading.Thread(target=mcs, daemon=True)
    th.start()
    r = cli("can-selftest", "--port", path, "--yes", "--hold", "0.5")
    th.join(3)
    assert r.code == ExitStatus.FAILED, r.err
    last = r.err.strip().splitlines()[-1]
    assert last.startswith("error: serial port failed: ") and "Traceback" not in r.err
    assert [ln for ln in r.err.strip().splitlines() if not ln.startswith("steer ")] == [last]


def test_library_log_lines_are_taken_not_printed(capfd):
    import logging

    from av4ev_cli.links.library_logs import captured

    got = []
    with captured(got.append):
        logging.getLogger("can.interfaces.slcan").warning("an adapter said %s", "something")
        logging.getLogger("cantools.database").warning("Overwriting message")
    assert [r.getMessage() for r in got] == ["an adapter said something", "Overwriting message"]
    assert capfd.readouterr().err == ""
    assert logging.getLogger("can").propagate and not logging.getLogger("can").handlers
