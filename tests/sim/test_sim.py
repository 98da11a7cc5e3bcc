"""The simulated kart (bicycle over plant.py), its sensors and faults, and the rendered camera."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import SimConfig
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback
from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.perception.pipeline import Perception
from av4ev_cli.perception.scan import FREE, HIT
from av4ev_cli.sim.faults import Faults, parse_fault
from av4ev_cli.sim.kinematic_kart import KartState, SimKart
from av4ev_cli.sim.sim_backend import SimBackend
from av4ev_cli.sim.sim_camera import SimCamera
from av4ev_cli.track import Track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
VEH = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")


def straight_track(length=200.0, half=2.75) -> Track:
    x = np.arange(0.0, length, 0.5)
    return Track("straight", np.column_stack([x, np.zeros_like(x)]), np.full(len(x), half), np.full(len(x), half),
                 False)


def test_kart_reaches_the_commanded_speed_and_stops():
    k = SimKart(VEH, KartState(0.0, 0.0, 0.0))
    k.command(0.0, 3.0)
    for _ in range(2000):
        k.step(0.005)
    assert k.state.speed_mps == pytest.approx(3.0, abs=0.05)
    assert k.state.x_m > 20 and abs(k.state.y_m) < 1e-9
    k.command(0.0, 0.0)
    for _ in range(1000):
        k.step(0.005)
    assert k.state.speed_mps == pytest.approx(0.0, abs=0.05)


def test_full_lock_turning_radius_and_quantised_steer():
    k = SimKart(VEH, KartState(0.0, 0.0, 0.0))
    k.command(54.6, 2.0)
    assert k.steer_cmd_deg == 55.0  # whole degrees, as the CAN frame carries
    pts = []
    for i in range(4000):
        k.step(0.005)
        if i > 2000:
            pts.append((k.state.x_m, k.state.y_m))
    p = np.array(pts)
    centre = p.mean(axis=0)
    r = np.hypot(*(p - centre).T).mean()
    assert r == pytest.approx(VEH.min_turn_radius_m, rel=0.03)  # about 2 m
    assert k.yaw_rate_radps > 0  # positive shaft angle turns left


def test_sensor_rates_determinism_and_faults():
    def run(faults: Faults, seed=3):
        be = SimBackend(VEH, KartState(0.0, 0.0, 0.0), SimConfig(), seed, faults)
        be.send(0.0, 2.0)
        return be.advance(0.0) + be.advance(3.0)

    a, b = run(Faults()), run(Faults())
    assert [type(s) for s in a] == [type(s) for s in b]
    assert [getattr(s, "x_m", 0) for s in a] == [getattr(s, "x_m", 0) for s in b]
    fixes = [s for s in a if isinstance(s, GnssFix)]
    assert len(fixes) == 31 and len([s for s in a if isinstance(s, ImuSample)]) == 301
    assert len([s for s in a if isinstance(s, McsFeedback)]) == 61
    drop = run(Faults((parse_fault("gnss-dropout@1:1"),)))
    ts = [s.t_s for s in drop if isinstance(s, GnssFix)]
    assert not any(1.0 <= t < 2.0 for t in ts) and len(ts) == 21
    nan = run(Faults((parse_fault("sensor-nan@1:0.5"),)))
    assert any(isinstance(s, GnssFix) and math.isnan(s.x_m) for s in nan)
    assert any(isinstance(s, McsFeedback) and math.isnan(s.speed_mps) for s in nan)
    silent = run(Faults((parse_fault("mcs-silent@1:1"),)))
    assert len([s for s in silent if isinstance(s, McsFeedback)]) == 41
    bias = run(Faults((parse_fault("imu-bias@1:0.5"),)))
    yaw = {round(s.t_s, 2): s.yaw_rad for s in bias if isinstance(s, ImuSample)}
    assert yaw[2.0] == pytest.approx(0.5, abs=0.05) and yaw[0.5] == pytest.approx(0.0, abs=0.05)


@pytest.mark.parametrize("spec", ["gnss-dropout", "foo@1:2", "gnss-dropout@x:2", "camera-freeze@1:0",
                                  "mcs-silent@-1:2", "sensor-nan@1:nan"])
def test_bad_fault_specs(spec):
    with pytest.raises(InputError, match="sim_fault"):
        parse_fault(spec)


def test_camera_sees_the_edges_through_the_real_pipeline():
    cal = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
    tr = straight_track()
    cam = SimCamera(cal, tr, 640, 360, noise_sigma=3.0, seed=1)
    per = Perception(cal, 640, 360)
    f1 = cam.frame(20.0, 0.0, 0.0)
    assert f1.shape == (360, 640, 3) and f1.dtype == np.uint8
    scan = per(f1)
    a, r, st = scan.angles_rad, scan.ranges_m, scan.status
    ahead = int(np.argmin(np.abs(a)))
    assert st[ahead] == FREE
    # edges 2.75 m either side of the reference point (0.2 m ahead of the axle): a ray at angle
    # theta meets the edge at 2.75 / sin(theta)
    for deg in (25.0, -25.0, 35.0, -35.0):
        i = int(np.argmin(np.abs(a - math.radians(deg))))
        assert st[i] == HIT
        assert r[i] == pytest.approx(2.75 / abs(math.sin(a[i])), rel=0.12)
    # off to the left by 1 m: the left edge comes nearer
    s2 = per(cam.frame(20.0, 1.0, 0.0))
    i = int(np.argmin(np.abs(a - math.radians(30))))
    assert s2.ranges_m[i] == pytest.approx(1.75 / math.sin(a[i]), rel=0.15)
    # same seed, same frames
    cam2 = SimCamera(cal, tr, 640, 360, noise_sigma=3.0, seed=1)
    assert np.array_equal(cam2.frame(20.0, 0.0, 0.0), f1)


def test_backend_camera_frames_at_30_fps_and_freeze():
    cal = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
    cam = SimCamera(cal, straight_track(), 320, 180, 0.0, 0)
    be = SimBackend(VEH, KartState(5.0, 0.0, 0.0), SimConfig(camera_latency_s=0.0), 0,
                    Faults((parse_fault("camera-freeze@0.5:0.3"),)), cam)
    out = be.advance(0.0) + be.advance(1.0)
    ts = [s.t_s for s in out if isinstance(s, CameraFrame)]
    assert not any(0.5 <= t < 0.8 for t in ts)
    assert len(ts) == 31 - 9
    # with a capture-to-loop latency, frames arrive later but keep their capture stamps
    late = SimBackend(VEH, KartState(5.0, 0.0, 0.0), SimConfig(camera_latency_s=0.1), 0, Faults(), cam)
    first = [s.t_s for s in late.advance(0.05) if isinstance(s, CameraFrame)]
    assert first == []
    got = [s.t_s for s in late.advance(0.1) if isinstance(s, CameraFrame)]
    assert got == [0.0]


def test_gnss_float_episode_is_noisier_and_reported():
    def fixes(faults: Faults):
        be = SimBackend(VEH, KartState(0.0, 0.0, 0.0), SimConfig(), 1, faults)
        return [s for s in be.advance(0.0) + be.advance(20.0) if isinstance(s, GnssFix)]

    f = fixes(Faults((parse_fault("gnss-float@5:10"),)))
    fl = [s for s in f if 5.0 <= s.t_s < 15.0]
    fx = [s for s in f if s.t_s < 5.0 or s.t_s >= 15.0]
    assert {s.quality for s in fl} == {"rtk-float"} and {s.quality for s in fx} == {"rtk-fixed"}
    spread = lambda a: float(np.std([s.x_m for s in a]))  # noqa: E731 - the kart stands at x = 0.3 (antenna)
    assert spread(fl) > 3 * spread(fx)
