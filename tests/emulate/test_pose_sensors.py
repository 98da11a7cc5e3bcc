"""The emulator's GNSS receiver and BNO055 on ptys, read through the toolkit's own GNSS source and IMU link."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import kart_config

from av4ev_cli.errors import ExitStatus
from av4ev_cli.geo import geodetic_to_local
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.heading import HeadingParser, yaw_from_heading
from av4ev_cli.links import bno055_protocol
from av4ev_cli.links.imu_link import ImuLink
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def sensors_emu(kart):
    from av4ev_cli.track import load_track

    emu = kart(**kart_config(pose=True, imu_heading_offset_deg=250.0, slcan_pty=False, seed=1))
    return emu, load_track(REPO / "tracks" / "purdue-gp.yaml"), load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")


def test_gnss_pty_reports_the_main_antenna_and_the_dual_antenna_heading(sensors_emu):
    import serial

    from av4ev_cli.gnss.sources.serial import serial_port

    emu, track, veh = sensors_emu
    heads = HeadingParser()

    class Tee:  # the bytes also go to the heading parser, as the kart backend does
        def __init__(self) -> None:
            self.p = serial.Serial(emu.gnss_port, 115200, timeout=0.1)

        def read(self, n: int) -> bytes:
            d = self.p.read(n)
            self.got = list(heads.feed(d))
            self.all = getattr(self, "all", []) + self.got
            return d

        @property
        def in_waiting(self) -> int:
            return self.p.in_waiting

        def close(self) -> None:
            self.p.close()

    tee = Tee()
    src = serial_port(emu.gnss_port, 115200, opener=lambda: tee)
    fixes: list[Fix] = []
    end = time.monotonic() + 1.2
    for item in src:
        if isinstance(item, Fix):
            fixes.append(item)
        if time.monotonic() > end:
            break
    src.close()
    assert len(fixes) >= 8  # 10 Hz
    x, y, _ = geodetic_to_local(np.array([f.lat_deg for f in fixes]), np.array([f.lon_deg for f in fixes]),
                                np.zeros(len(fixes)), track.origin, track.projection)
    x0, y0, yaw0 = emu.cfg.start_pose
    ax, ay = veh.gnss.antenna_x_m, veh.gnss.antenna_y_m
    ex = x0 + ax * math.cos(yaw0) - ay * math.sin(yaw0)
    ey = y0 + ax * math.sin(yaw0) + ay * math.cos(yaw0)
    assert float(np.median(x)) == pytest.approx(ex, abs=0.05)  # RTK noise of ~1 cm
    assert float(np.median(y)) == pytest.approx(ey, abs=0.05)
    assert tee.all and {h.kind for h in tee.all} == {"HDT"}
    yaw = yaw_from_heading(tee.all[-1].heading_deg, veh.gnss.heading_offset_deg)
    assert math.remainder(yaw - yaw0, 2 * math.pi) == pytest.approx(0.0, abs=1e-3)


def test_imu_pty_reads_the_arbitrary_heading_and_the_turn_rate(sensors_emu):
    emu, _, _ = sensors_emu
    got: list[bno055_protocol.Motion] = []
    link = ImuLink(emu.imu_port, time.monotonic, rate_hz=100.0)
    link.add_listener(lambda t, m: got.append(m))
    try:
        link.require_mode()
        link.start()
        time.sleep(0.4)
    finally:
        link.close()
    assert len(got) > 20
    yaw0 = emu.cfg.start_pose[2]
    assert got[-1].heading_deg == pytest.approx((250.0 - math.degrees(yaw0)) % 360.0, abs=0.1)
    assert got[-1].yaw_rate_radps == 0.0  # standing still


def test_emulate_cli_refuses_bad_pose_options(cli, tmp_path):
    (tmp_path / "g").write_text("x")
    r = cli("emulate", "--gnss-link", tmp_path / "g", "--duration", "0.1")
    assert r.code == ExitStatus.USAGE and "--gnss-link" in r.err
    r = cli("emulate", "--gnss-link", tmp_path / "g2", "--gnss-heading", "xyz", "--duration", "0.1")
    assert r.code == ExitStatus.USAGE and "--gnss-heading" in r.err


def test_emulate_cli_makes_the_gnss_and_imu_links(cli, tmp_path):
    r = cli("emulate", "--gnss-link", tmp_path / "gnss", "--imu-link", tmp_path / "imu", "--duration", "0.2",
            "--json")
    assert r.code == ExitStatus.OK, r.err
    s = r.json()
    assert s["gnss_port"].startswith("/dev/") and s["imu_port"].startswith("/dev/")
    assert not (tmp_path / "gnss").exists()  # the links are removed when the emulator stops
