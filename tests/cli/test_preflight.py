"""``av4ev preflight`` end to end against the software kart (``av4ev emulate`` in this process)."""

from __future__ import annotations

from pathlib import Path

import pytest

from av4ev_cli.emulate.emulator import pose_sensors
from av4ev_cli.errors import ExitStatus
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
DURATION = "1.5"


@pytest.fixture
def sensors() -> dict:
    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    vehicle = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    return pose_sensors(track, vehicle, gnss=True, imu=True)


def run(cli, emu, *extra: str, kill: bool = True) -> tuple[int, dict]:
    args = ["preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--imu-port", emu.imu_port,
            "--interface", "virtual", "--channel", emu.channel, "--duration", DURATION, "--json", *extra]
    if kill:
        args.append("--kill-switch-tested")
    r = cli(*args)
    assert r.code in (ExitStatus.OK, ExitStatus.FAILED), r.err
    return r.code, r.json()


def by_status(out: dict, status: str) -> dict[str, dict]:
    return {c["name"]: c for c in out["checks"] if c["status"] == status}


def test_all_pass(cli, kart, sensors):
    emu = kart(**sensors)
    code, out = run(cli, emu)
    assert code == ExitStatus.OK and out["ok"] is True, by_status(out, "FAIL")
    assert not by_status(out, "FAIL") and not by_status(out, "WARN")
    passed = by_status(out, "PASS")
    for name in ("MCS info", "MCS corrupt frames", "MCS standing", "MCS neutral echo", "kill switch", "CAN senders",
                 "CAN error frames", "CAN bus load", "GNSS fix", "GNSS rate", "GNSS on track", "GNSS heading",
                 "IMU calibration", "IMU yaw rate", "track file", "vehicle file", "calibration file", "disk"):
        assert name in passed, (name, out["checks"])
    assert passed["GNSS fix"]["value"].startswith("rtk-fixed")
    # the emulator's kart stands on the start line: the antenna is its lever arm (about 0.5 m) away
    assert float(passed["GNSS start line"]["value"].split()[0]) < 1.0
    assert set(out["checks"][0]) == {"name", "status", "value", "limit", "hint"}
    # only neutral went to the MCS: the emulator's last command is steer 0, speed 0, and the kart stood still
    assert emu.stats.commands > 5 and (emu.command.steer_deg, emu.command.speed_mps) == (0.0, 0.0)
    assert emu.state.speed_mps == 0.0


def test_silent_can_node_fails_only_the_can_check(cli, kart, sensors):
    emu = kart(silence=frozenset({0x102}), **sensors)
    code, out = run(cli, emu)
    assert code == ExitStatus.FAILED and out["ok"] is False
    assert out["failed"] == ["CAN senders"]
    hint = by_status(out, "FAIL")["CAN senders"]["hint"]
    assert "EBS: 0x102 EBS_Feedback silent (expected 5 Hz)" in hint and "ECU is off, unplugged or crashed" in hint
    assert "0x101" not in hint and "0x103" not in hint


def test_corrupt_serial_fails_the_mcs_check(cli, kart, sensors):
    emu = kart(corrupt_serial=0.5, seed=1, **sensors)
    code, out = run(cli, emu)
    assert code == ExitStatus.FAILED
    failed = by_status(out, "FAIL")
    assert "MCS corrupt frames" in failed and "USB-TTL" in failed["MCS corrupt frames"]["hint"]
    assert all(name.startswith("MCS") for name in failed), failed  # nothing but the MCS link


def test_gnss_float_fails_gnss_for_pursuit(cli, kart, sensors):
    emu = kart(gnss_fix="float", **sensors)
    code, out = run(cli, emu)
    assert code == ExitStatus.FAILED and out["failed"] == ["GNSS fix"]
    fix = by_status(out, "FAIL")["GNSS fix"]
    assert fix["value"].startswith("rtk-float") and fix["limit"] == "≥ rtk-fixed" and "corrections" in fix["hint"]


def test_gnss_float_allowed_with_min_fix(cli, kart, sensors):
    emu = kart(gnss_fix="float", **sensors)
    code, out = run(cli, emu, "--min-fix", "rtk-float")
    assert code == ExitStatus.OK and by_status(out, "PASS")["GNSS fix"]["value"].startswith("rtk-float")


def test_no_kill_switch_confirmation_fails(cli, kart, sensors):
    emu = kart(**sensors)
    code, out = run(cli, emu, kill=False)
    assert code == ExitStatus.FAILED and out["failed"] == ["kill switch"]
    assert "--kill-switch-tested" in by_status(out, "FAIL")["kill switch"]["hint"]
    assert out["kill_switch_tested"] is False


def test_required_device_missing_fails_and_others_skip(cli, kart):
    emu = kart()
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--duration", "0.5", "--kill-switch-tested", "--json")
    out = r.json()
    assert r.code == ExitStatus.FAILED
    fails = by_status(out, "FAIL")
    assert "GNSS" in fails and "--gnss-port" in fails["GNSS"]["hint"] and "GNSS heading" in fails
    skipped = by_status(out, "SKIP")
    assert "CAN" in skipped and "IMU" in skipped


def test_table_with_one_hint_line_per_failure(cli, kart):
    emu = kart(silence=frozenset({0x103}))
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--interface", "virtual", "--channel", emu.channel,
            "--duration", "1.0")
    assert r.code == ExitStatus.FAILED
    assert "CAN senders" in r.err and "NO GO" in r.err
    hints = [ln for ln in r.err.splitlines() if ln.startswith("FAIL ")]
    assert any(ln.startswith("FAIL CAN senders:") and "0x103" in ln for ln in hints)
    assert any(ln.startswith("FAIL kill switch:") for ln in hints)
    assert any(ln.startswith("FAIL GNSS:") for ln in hints)


@pytest.mark.parametrize("args, where", [
    (["--mode", "fast"], "--mode"),
    (["--duration", "-1"], "--duration"),
    (["--min-fix", "great"], "--min-fix"),
    (["--mcs-port", "/nonexistent/tty"], "--mcs-port"),
    (["--gnss-port", "/dev/null0", "--gpsd", "localhost:2947"], "preflight"),
])
def test_bad_usage_exits_2(cli, args, where):
    r = cli("preflight", "--kill-switch-tested", "--duration", "0.2", *args)
    assert r.code == ExitStatus.USAGE, r.err
    assert where in r.err and "Traceback" not in r.err


def _video(path: Path, frame_of, n: int = 60) -> Path:
    import cv2

    frames = [frame_of(i) for i in range(n)]
    h, wid = frames[0].shape[:2]
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (wid, h))
    assert w.isOpened()
    for f in frames:
        w.write(f)
    w.release()
    return path


def test_reactive_camera_dark_and_frozen(cli, kart, tmp_path):
    import numpy as np

    rng = np.random.default_rng(0)
    dark = _video(tmp_path / "dark.avi", lambda i: rng.integers(0, 8, (90, 160, 3), dtype=np.uint8))
    frozen = _video(tmp_path / "frozen.avi", lambda i: np.full((90, 160, 3), 120, np.uint8))
    emu = kart()
    out = {}
    for name, video in (("dark", dark), ("frozen", frozen)):
        r = cli("preflight", "--mode", "reactive", "--mcs-port", emu.mcs_port, "--camera", video, "--duration", "1.0",
                "--kill-switch-tested", "--json")
        assert r.code == ExitStatus.FAILED, r.err
        out[name] = r.json()
    assert "camera exposure" in out["dark"]["failed"]
    assert set(out["dark"]["failed"]) <= {"camera exposure", "camera perceive"}  # black frames show no grass
    assert "exposure" in by_status(out["dark"], "FAIL")["camera exposure"]["hint"]
    assert "camera rate" in out["frozen"]["failed"] and "camera exposure" not in out["frozen"]["failed"]
    assert "frozen" in by_status(out["frozen"], "FAIL")["camera rate"]["hint"]
    # reactive needs no GNSS: not given is a SKIP there
    assert "GNSS" in by_status(out["dark"], "SKIP")


def test_reactive_rendered_camera_passes(cli, kart, tmp_path):
    import math

    from av4ev_cli.perception.calibration import load_calibration
    from av4ev_cli.sim.sim_camera import SimCamera

    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    cal = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
    cam = SimCamera(cal, track, 640, 360, 2.0, 0)
    (x0, y0), (x1, y1) = track.xy_m[0], track.xy_m[1]
    yaw = math.atan2(y1 - y0, x1 - x0)
    video = _video(tmp_path / "track.avi", lambda i: cam.frame(float(x0), float(y0), yaw), n=45)
    emu = kart()
    r = cli("preflight", "--mode", "reactive", "--mcs-port", emu.mcs_port, "--camera", video, "--duration", "1.0",
            "--kill-switch-tested", "--json")
    out = r.json()
    assert r.code == ExitStatus.OK, out["failed"]
    passed = by_status(out, "PASS")
    assert {"camera rate", "camera age", "camera exposure", "camera perceive"} <= set(passed), out["checks"]
    assert "left" in passed["camera perceive"]["value"] and "right" in passed["camera perceive"]["value"]


def test_camera_frame_not_of_the_calibration_fails_perceive(cli, kart, tmp_path):
    import numpy as np

    rng = np.random.default_rng(0)
    square = _video(tmp_path / "square.avi", lambda i: rng.integers(60, 200, (96, 96, 3), dtype=np.uint8), n=45)
    emu = kart()
    r = cli("preflight", "--mode", "reactive", "--mcs-port", emu.mcs_port, "--camera", square, "--duration", "0.5",
            "--kill-switch-tested", "--json")
    assert r.code == ExitStatus.FAILED, r.err
    fail = by_status(r.json(), "FAIL")["camera perceive"]
    assert "aspect ratio" in fail["hint"] and "--calibration" in fail["hint"]


# --- the verdict file, and RTK corrections over NTRIP -------------------------------------------------

def test_the_verdict_is_kept_with_the_kill_switch_answer(cli, kart, sensors, tmp_path):
    import json

    emu = kart(**sensors)
    code, out = run(cli, emu)
    kept = json.loads(Path(out["log_path"]).read_text())
    assert Path(out["log_path"]).parent.name == "runs" and Path(out["log_path"]).name.endswith("-preflight.json")
    assert kept["ok"] == out["ok"] and kept["checks"] == out["checks"] and kept["written_utc"].endswith("+00:00")
    assert kept["kill_switch_tested"] is True and kept["kill_switch_answer"] == "flag"
    code, out = run(cli, emu, "--log", str(tmp_path / "pf.json"), kill=False)
    assert code == ExitStatus.FAILED and json.loads((tmp_path / "pf.json").read_text())["kill_switch_answer"] == "no"
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--log", tmp_path / "pf.json", "--duration", "0.2")
    assert r.code == ExitStatus.USAGE and "--force" in r.err  # the earlier verdict is not replaced


@pytest.fixture
def caster(shared_data, monkeypatch):
    import sys

    sys.path.insert(0, str(REPO / "tests" / "gnss"))
    from _caster import Caster

    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", "s3cret-Pw")
    c = Caster((shared_data / "rtcm" / "pygpsdata-NTRIP-1300-1302.log").read_bytes(), hold_s=None)
    yield c
    c.stop()


def test_ntrip_corrections_are_checked(cli, kart, sensors, caster):
    emu = kart(**sensors)
    code, out = run(cli, emu, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1", "--gga-interval", "0.5")
    assert code == ExitStatus.OK, by_status(out, "FAIL")
    passed = by_status(out, "PASS")
    assert "NTRIP corrections" in passed and "RTCM to receiver" in passed, out["checks"]
    assert "frames" in passed["NTRIP corrections"]["value"]
    assert caster.gga  # the VRS mountpoint got the receiver's position
    assert "s3cret-Pw" not in str(out)


def test_ntrip_wrong_mountpoint_and_bad_password(cli, kart, sensors, caster, monkeypatch):
    emu = kart(**sensors)
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--duration", "0.5",
            "--kill-switch-tested", "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/NOPE")
    assert r.code == ExitStatus.USAGE and "VRS1" in r.err and "Traceback" not in r.err  # the caster's mountpoints are listed
    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", "wrong")
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--duration", "0.5",
            "--kill-switch-tested", "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1")
    assert r.code == ExitStatus.FAILED and "401" in r.err and "wrong" not in r.err


def test_ntrip_needs_a_receiver(cli, kart, sensors, caster):
    emu = kart(**sensors)
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--ntrip", f"ntrip://kart@127.0.0.1:{caster.port}/VRS1")
    assert r.code == ExitStatus.USAGE and "--ntrip needs a live receiver: --gnss-port or --gpsd" in r.err
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gpsd", "127.0.0.1:1", "--ntrip",
            f"ntrip://kart@127.0.0.1:{caster.port}/VRS1")
    assert r.code == ExitStatus.USAGE and "--rtcm-port" in r.err


def test_the_verdict_never_replaces_an_input(cli, tmp_path):
    import shutil

    for flag, name, src in (("--track", "t.yaml", REPO / "tracks" / "purdue-gp.yaml"),
                            ("--vehicle", "v.yaml", REPO / "calibrations" / "av4ev-gokart.yaml"),
                            ("--calibration", "c.yaml", REPO / "calibrations" / "oakd-bev.yaml")):
        mine = tmp_path / name
        shutil.copy(src, mine)
        before = mine.read_bytes()
        r = cli("preflight", flag, mine, "--log", mine, "--force", "--duration", "0.2", "--kill-switch-tested")
        assert r.code == ExitStatus.USAGE and "is the same file as the input" in r.err, (flag, r.err)
        assert mine.read_bytes() == before


def test_the_drive_log_never_replaces_the_vehicle_file(cli, tmp_path):
    import shutil

    mine = tmp_path / "v.yaml"
    shutil.copy(REPO / "calibrations" / "av4ev-gokart.yaml", mine)
    before = mine.read_bytes()
    r = cli("drive", "--mode", "pursuit", "--duration", "0.5", "--vehicle", mine, "--log", mine, "--force")
    assert r.code == ExitStatus.USAGE and "is the same file as the input" in r.err and mine.read_bytes() == before


def test_one_device_for_two_options_is_refused(cli, kart, sensors, tmp_path):
    emu = kart(**sensors)
    r = cli("preflight", "--mcs-port", emu.mcs_port, "--gnss-port", emu.gnss_port, "--rtcm-port", emu.mcs_port,
            "--ntrip", "ntrip://u@127.0.0.1:2101/M", "--duration", "0.2")
    assert r.code == ExitStatus.USAGE and "--rtcm-port" in r.err and "is the same device as --mcs-port" in r.err
    r = cli("preflight", "--mcs-port", emu.gnss_port, "--gnss-port", emu.gnss_port, "--duration", "0.2")
    assert r.code == ExitStatus.USAGE and "is the same device as --mcs-port" in r.err
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
            emu.gnss_port, "--imu-port", emu.mcs_port, "--arm")
    assert r.code == ExitStatus.USAGE and "--imu-port" in r.err and "same device" in r.err
    assert emu.stats.commands == 0  # refused before anything was opened


def test_devices_unplugged_while_listening_fail_as_lost(cli, kart, sensors):
    import threading

    emu = kart(**sensors)
    t = threading.Timer(0.6, emu.close)  # the kart's USB hub pulled out mid-check
    t.start()
    try:
        code, out = run(cli, emu)
    finally:
        t.cancel()
    assert code == ExitStatus.FAILED
    failed = by_status(out, "FAIL")
    assert failed["GNSS link"]["value"] == "port lost" and "receiver's port failed" in failed["GNSS link"]["hint"]
    assert failed["MCS link"]["value"] == "port lost"
