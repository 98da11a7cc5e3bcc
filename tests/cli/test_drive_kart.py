"""``av4ev drive --backend kart`` against the software kart (``av4ev_cli.emulate``): the MCS on a pty,
frames from a video file rendered by the simulator's camera."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from conftest import kart_config
from mcap.reader import make_reader

from av4ev_cli.errors import ExitStatus
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.sim.sim_camera import SimCamera
from av4ev_cli.track import Track

REPO = Path(__file__).resolve().parents[2]
PREFLIGHT_OK = ("--kill-switch-tested", "--preflight-duration", "1")  # the operator tested it; a short check


def straight_video(path: Path, seconds: float) -> None:
    import cv2

    cal = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
    x = np.arange(0.0, 200.0, 0.5)
    tr = Track("straight", np.column_stack([x, np.zeros_like(x)]), np.full(len(x), 2.75), np.full(len(x), 2.75),
               False)
    cam = SimCamera(cal, tr, 640, 360, 2.0, 0)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 360))
    assert w.isOpened()
    for i in range(int(seconds * 30)):
        w.write(cam.frame(10.0 + i * 0.1, 0.0, 0.0))
    w.release()


@pytest.fixture
def emulator(kart):
    return kart(**kart_config(slcan_pty=False))


def test_reactive_on_the_emulated_kart(cli, tmp_path, emulator):
    video = tmp_path / "cam.avi"
    straight_video(video, 2.0)
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", emulator.mcs_port, "--camera", video,
            "--arm", "--duration", "3.0", "--log", tmp_path / "k.mcap", "--json", *PREFLIGHT_OK)
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["backend"] == "kart"
    assert emulator.stats.commands > 40  # 30 Hz for 3 s
    # the video ends after 2 s: the camera goes stale and the kart is stopped
    assert [x["reason"] for x in s["stops"]][-1] == "camera-stale"
    assert 2.0 < s["stops"][-1]["t_s"] < 2.6
    assert emulator.command.speed_mps == 0.0  # the last thing the MCS heard is a stop
    with open(tmp_path / "k.mcap", "rb") as f:
        msgs = [(c.topic, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages(
            topics=["/mcs/feedback", "/drive/command"])]
    fb = [d for t, d in msgs if t == "/mcs/feedback"]
    cmds = [d for t, d in msgs if t == "/drive/command"]
    assert len(fb) > 20  # info reports at 20 Hz came back over the serial link
    assert max(c["speed_mps"] for c in cmds) > 3.0  # it drove while it saw the track
    assert max(x["speed_mps"] for x in fb) > 0.5


def test_the_operator_arms_at_the_prompt_and_anything_else_sends_nothing(cli, tmp_path, emulator):
    video = tmp_path / "cam.avi"
    straight_video(video, 1.0)
    args = ("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", emulator.mcs_port, "--camera", video,
            "--duration", "1.5", "--json", *PREFLIGHT_OK)
    r = cli(*args, "--log", tmp_path / "no.mcap", stdin="arm\n")  # not the word: aborted before anything is sent
    assert r.code == ExitStatus.USAGE and "not armed; nothing was sent to the kart" in r.err
    assert "Type ARM" in r.err
    assert (emulator.command.steer_deg, emulator.command.speed_mps) == (0.0, 0.0)  # the preflight's neutral only
    r = cli(*args, "--log", tmp_path / "yes.mcap", stdin="ARM\n")
    assert r.code == ExitStatus.OK, r.err
    assert emulator.stats.commands > 20 and emulator.command.speed_mps == 0.0  # drove, and ended on a stop


def test_kart_needs_arming_and_reactive(cli, tmp_path):
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", "/dev/null", "--camera", "0")
    assert r.code == ExitStatus.USAGE and "--arm" in r.err  # not a terminal and no --arm: nothing is sent
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", "/dev/null", "--arm")
    assert r.code == ExitStatus.USAGE and "--gnss-port DEVICE or --gpsd" in r.err
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", "/dev/null", "--gpsd", "h:1", "--arm")
    # gpsd without an IMU is allowed (its ATT reports carry a dual-antenna heading): the devices are opened
    assert r.code == ExitStatus.USAGE and "--mcs-port: cannot open the serial port /dev/null" in r.err
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", "/dev/null", "--camera", "0",
            "--imu-port", "/dev/null", "--arm")
    assert r.code == ExitStatus.USAGE and "only with --mode pursuit" in r.err
    r = cli("drive", "--mode", "pursuit", "--imu-port", "/dev/null")
    assert r.code == ExitStatus.USAGE and "only with --backend kart" in r.err
    r = cli("drive", "--mode", "reactive", "--mcs-port", "/dev/null")
    assert r.code == ExitStatus.USAGE and "only with --backend kart" in r.err
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", str(tmp_path / "nope"),
            "--camera", "0", "--arm", "--log", tmp_path / "n.mcap")
    assert r.code == ExitStatus.USAGE and "--mcs-port" in r.err


def test_nothing_before_arming_and_only_stops_once_disarmed(emulator):
    import time

    from av4ev_cli.drive.kart_backend import KartBackend

    be = KartBackend(emulator.mcs_port, None, auto_rearm=False)
    be.start()
    try:
        def heard(steer, speed):
            be.send(steer, speed)
            time.sleep(0.15)  # the emulator ticks at 100 Hz
            return emulator.command

        heard(10.0, 3.0)
        assert emulator.stats.commands == 0  # not armed: nothing on the wire
        be.arm()
        assert heard(10.0, 3.0).speed_mps == pytest.approx(3.0)
        be.disarm()  # a safety stop on the kart
        c = heard(10.0, 3.0)
        assert c.speed_mps == 0.0 and c.steer_deg == pytest.approx(10.0)
        be.arm()
        assert heard(-5.0, 2.0).speed_mps == pytest.approx(2.0)
        samples = be.advance(be.clock())
        assert any(s.__class__.__name__ == "McsFeedback" for s in samples)  # info reports came back
    finally:
        be.close()


# --- pursuit on the emulated kart: GNSS and BNO055 on ptys ----------------------------------------


@pytest.fixture
def pose_kart(kart):
    return kart(**kart_config(pose=True, imu_heading_offset_deg=222.0, slcan_pty=False, seed=3))


def _read(path: Path, topics: list[str]) -> list[tuple[str, float, dict]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time / 1e9, json.loads(m.data)) for _, c, m in make_reader(f).iter_messages(
            topics=topics)]


def test_pursuit_on_the_emulated_kart_drives_and_stops_when_gnss_goes_silent(cli, tmp_path, pose_kart):
    import math

    emu = pose_kart
    x0, y0, _ = emu.cfg.start_pose
    truth: list = []

    def go_silent() -> None:
        emu.gnss_silent = True
        truth.append(emu.gnss_truth)  # the rear axle when the last epoch went out

    def silent_once_driving() -> None:  # 3.2 s after the first command that moves (the preflight comes first)
        import time

        end = time.monotonic() + 30.0
        while emu.command.speed_mps <= 0.0 and time.monotonic() < end:
            time.sleep(0.01)
        time.sleep(3.2)
        go_silent()

    silence = threading.Thread(target=silent_once_driving, daemon=True)
    silence.start()
    try:
        r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
                emu.gnss_port, "--imu-port", emu.imu_port, "--arm", "--duration", "5.0", "--log-raw",
                "--log", tmp_path / "p.mcap", "--json", *PREFLIGHT_OK)
    finally:
        silence.join(1.0)
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["backend"] == "kart" and s["mode"] == "pursuit"
    assert s["preflight"] == {"ok": True, "failed": [], "skipped_failures": False}
    assert s["off_track_events"] == 0 and s["max_cross_track_error_m"] < 1.5
    from mcap_protobuf.decoder import DecoderFactory

    with open(tmp_path / "p.mcap", "rb") as f:
        poses = [(m.log_time, d.pose.position) for _, _, m, d in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/ekf/pose"])]
    assert emu.stats.commands > 150  # 50 Hz for 5 s reached the emulated MCS
    moved = math.hypot(emu.pose[0] - x0, emu.pose[1] - y0)
    assert moved > 3.0  # the kart drove
    reasons = [x["reason"] for x in s["stops"]]
    assert "gnss-stale" in ",".join(reasons)
    assert emu.command.speed_mps == 0.0  # the last thing the MCS heard is a stop
    msgs = _read(tmp_path / "p.mcap", ["/raw/gnss", "/drive/command", "/drive/watchdog", "/raw/imu"])
    cmds = [d for t, _, d in msgs if t == "/drive/command"]
    assert max(c["speed_mps"] for c in cmds) > 1.0 and cmds[-1]["speed_mps"] == 0.0
    stop_t = next(x["t_s"] for x in s["stops"] if "gnss-stale" in x["reason"])
    last_fix = max(d["t_s"] for topic, _, d in msgs if topic == "/raw/gnss" and d["t_s"] < stop_t)
    assert 0.5 < stop_t - last_fix < 0.6  # the stop goes out within a tick of the fix being 0.5 s old
    # the EKF (lever arm, heading convention, IMU alignment) puts the rear axle where the emulator had it
    t_log = next(t for topic, t, d in msgs if topic == "/raw/gnss" and d["t_s"] == last_fix)
    p = next(pos for t, pos in poses if t / 1e9 >= t_log)
    err = math.hypot(p.x - truth[0][0], p.y - truth[0][1])
    assert err < 0.25, err
    print(json.dumps(s["stops"]), f"moved {moved:.1f} m, last fix {last_fix:.2f} s, EKF error {err:.3f} m")
    exits = [d for t, _, d in msgs if t == "/drive/watchdog" and d.get("event") == "exit"]
    assert exits and exits[0]["stops_sent"] >= 3
    assert len([1 for t, _, _ in msgs if t == "/raw/imu"]) > 100  # the BNO055 at 50 Hz
    assert 3.0 < stop_t < 5.0


def test_pursuit_on_the_kart_refuses_missing_ports_clearly(cli, tmp_path, pose_kart):
    emu = pose_kart
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
            tmp_path / "nope", "--imu-port", emu.imu_port, "--arm", "--log", tmp_path / "a.mcap")
    assert r.code == ExitStatus.USAGE and "--gnss-port" in r.err and "Traceback" not in r.err
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
            emu.gnss_port, "--imu-port", emu.mcs_port, "--arm", "--log", tmp_path / "b.mcap")
    assert r.code == ExitStatus.USAGE and "--imu-port" in r.err  # the MCS is not a BNO055: no chip id answer
    assert emu.stats.commands == 0  # nothing reached the MCS


def test_kart_pose_aligns_the_imu_from_the_gnss_course_when_no_dual_antenna(pose_kart):
    """No HDT: the BNO055 heading is aligned once the kart drives straight and fast enough."""
    import math
    import time

    from av4ev_cli.drive.kart_pose import PoseConfig, PoseSensors

    emu = pose_kart
    emu.cfg = type(emu.cfg)(**{**emu.cfg.__dict__, "gnss_heading": "none"})
    t0 = time.monotonic()
    ps = PoseSensors(PoseConfig(emu.cfg.origin, emu.cfg.projection, emu.cfg.heading_offset_deg,
                                gnss_port=emu.gnss_port, imu_port=emu.imu_port, course_fixes=3),
                     lambda: time.monotonic() - t0)
    ps.start()
    try:
        time.sleep(0.6)
        assert ps.fixes >= 3 and not ps.heading_known and not ps.take()  # standing: nothing goes out
        emu.command = type(emu.command)(0.0, 3.0)  # straight ahead at 3 m/s, as if the MCS heard it
        end = time.monotonic() + 4.0
        while not ps.heading_known and time.monotonic() < end:
            time.sleep(0.05)
        assert ps.aligned_by == "gnss-course"
        time.sleep(0.3)
        out = ps.take()
    finally:
        ps.close()
    imu = [s for s in out if s.__class__.__name__ == "ImuSample"]
    assert imu and any(s.__class__.__name__ == "GnssFix" for s in out)
    assert math.remainder(imu[-1].yaw_rad - emu.pose[2], 2 * math.pi) == pytest.approx(0.0, abs=0.03)


def test_kart_pose_from_gpsd_with_the_bno055_aligned_on_the_course(pose_kart):
    """gpsd (no dual-antenna heading): TPV fixes with speed and track align the IMU, then fixes flow."""
    import itertools
    import math
    import sys
    import time

    from av4ev_cli.drive.kart_pose import PoseConfig, PoseSensors
    from av4ev_cli.geo import local_to_geodetic

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
    from _gpsd_server import GpsdServer, tpv

    emu = pose_kart
    lat, lon, _ = local_to_geodetic(12.0, -3.0, 0.0, emu.cfg.origin, emu.cfg.projection)
    fix = tpv(1717243200.0, float(lat), float(lon), speed=3.0, track=30.0)  # RTK fixed, 3 m/s on track 30
    srv = GpsdServer([itertools.repeat(fix)], period_s=0.1)  # THE test gpsd: a TPV every 0.1 s until closed
    t0 = time.monotonic()
    ps = PoseSensors(PoseConfig(emu.cfg.origin, emu.cfg.projection, emu.cfg.heading_offset_deg,
                                gpsd=srv.address, imu_port=emu.imu_port, course_fixes=3),
                     lambda: time.monotonic() - t0)
    ps.start()
    try:
        time.sleep(1.0)
        out = ps.take()
    finally:
        ps.close()
        srv.close()
    assert ps.aligned_by == "gnss-course"  # the emulated kart stands (yaw rate 0); gpsd says 3 m/s on track 30
    fixes = [s for s in out if s.__class__.__name__ == "GnssFix"]
    imu = [s for s in out if s.__class__.__name__ == "ImuSample"]
    assert fixes and fixes[-1].x_m == pytest.approx(12.0, abs=1e-3) and fixes[-1].y_m == pytest.approx(-3.0, abs=1e-3)
    assert fixes[-1].quality == "rtk-fixed"
    assert imu and imu[-1].yaw_rad == pytest.approx(math.radians(60.0), abs=0.01)  # 90 - 30 deg
