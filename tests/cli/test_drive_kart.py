"""``av4ev drive --backend kart`` against the software kart (``av4ev_cli.emulate``): the MCS on a pty,
frames from a video file rendered by the simulator's camera."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from av4ev_cli.emulate.kart import Emulator, EmulatorConfig
from av4ev_cli.links.dbc import load_dbc
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.plant import PlantParams
from av4ev_cli.sim.camera import SimCamera
from av4ev_cli.track import Track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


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
def emulator():
    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    emu = Emulator(EmulatorConfig(params=PlantParams.from_vehicle(veh), slcan_pty=False), load_dbc())
    emu.start()
    stop = threading.Event()
    th = threading.Thread(target=emu.run, kwargs={"stop": stop}, daemon=True)
    th.start()
    yield emu
    stop.set()
    th.join(2)
    emu.close()


def test_reactive_on_the_emulated_kart(cli, tmp_path, emulator):
    video = tmp_path / "cam.avi"
    straight_video(video, 2.0)
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", emulator.mcs_port, "--camera", video,
            "--arm", "--duration", "3.0", "--log", tmp_path / "k.mcap", "--json")
    assert r.code == 0, r.err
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


def test_kart_needs_arming_and_reactive(cli, tmp_path):
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", "/dev/null", "--camera", "0")
    assert r.code == 2 and "--arm" in r.err  # not a terminal and no --arm: nothing is sent
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", "/dev/null", "--camera", "0", "--arm")
    assert r.code == 2 and "heading source" in r.err
    r = cli("drive", "--mode", "reactive", "--mcs-port", "/dev/null")
    assert r.code == 2 and "only with --backend kart" in r.err
    r = cli("drive", "--mode", "reactive", "--backend", "kart", "--mcs-port", str(tmp_path / "nope"),
            "--camera", "0", "--arm", "--log", tmp_path / "n.mcap")
    assert r.code == 2 and "--mcs-port" in r.err


def test_nothing_before_arming_and_only_stops_once_disarmed(emulator):
    import time

    from av4ev_cli.drive.config import SimConfig
    from av4ev_cli.drive.kart import KartBackend

    be = KartBackend(emulator.mcs_port, None, SimConfig(), auto_rearm=False)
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
