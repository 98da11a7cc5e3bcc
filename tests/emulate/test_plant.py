"""The plant: the MCS speed law, its clamps, first-order lags, the steering slew limit."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from av4ev_cli.plant import ActuatorCommand, PlantParams, PlantState, mcs_command, mcs_speed_law, step
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("v_des", "v_meas", "throttle", "brake"), [
    (0.0, 0.0, 0.0, 0.0),  # standing, asked to stand: nothing (a stand cannot test the brake this way)
    (1.0, 1.0, 0.15, 0.0),  # 15 % holds 1 m/s
    (2.0, 0.0, 0.6, 0.0),  # 0.15 * 2 + 0.15 * 2
    (5.0, 0.0, 0.8, 0.0),  # clamped to 0.8
    (0.0, 1.5, 0.0, 0.0),  # err = -1.5 is not below -1.5: no brake yet
    (0.0, 2.0, 0.0, 37.5),  # (2 - 1.5) * 75
    (3.0, 5.0, 0.15, 37.5),  # the law brakes and drives at once here, as the firmware does
    (0.0, 4.0, 0.0, 150.0),  # (4 - 1.5) * 75 = 187.5, clamped to 150
    (0.0, 10.0, 0.0, 150.0),
])
def test_speed_law(v_des, v_meas, throttle, brake):
    t, b = mcs_speed_law(v_des, v_meas)
    assert t == pytest.approx(throttle) and b == pytest.approx(brake)


def test_mcs_command_clamps_steer_and_reverses():
    p = PlantParams()
    c = mcs_command(80.0, 1.0, 0.0, p)
    assert c.steer_deg == 55.0 and c.forward and c.throttle == pytest.approx(0.3)
    r = mcs_command(-10.0, -1.0, 0.0, p)
    assert r.steer_deg == -10.0 and not r.forward and r.throttle == pytest.approx(0.3)


def _run(cmd, seconds, p, state=None, dt=0.001):
    s = state or PlantState()
    for _ in range(round(seconds / dt)):
        s = step(s, cmd, dt, p)
    return s


def test_steering_slew_limit_then_lag():
    p = PlantParams(steer_rate_max_deg_s=100.0, steer_lag_s=0.05)
    s = _run(ActuatorCommand(steer_deg=40.0), 0.2, p)
    assert s.steer_deg == pytest.approx(20.0, abs=0.2)  # rate-limited: 100 deg/s x 0.2 s
    s = _run(ActuatorCommand(steer_deg=40.0), 1.0, p, s)
    assert s.steer_deg == pytest.approx(40.0, abs=0.01)
    s = _run(ActuatorCommand(steer_deg=90.0), 2.0, p, s)
    assert s.steer_deg == pytest.approx(55.0)  # the shaft clamp


def test_steering_first_order_lag_for_small_steps():
    p = PlantParams(steer_rate_max_deg_s=1e6, steer_lag_s=0.1)
    s = step(PlantState(), ActuatorCommand(steer_deg=1.0), 0.1, p)
    assert s.steer_deg == pytest.approx(1 - math.exp(-1))  # exact, whatever the step


def test_brake_lag():
    p = PlantParams(brake_build_up_s=0.2)
    s = _run(ActuatorCommand(brake_psi=100.0), 0.2, p)
    assert s.brake_psi == pytest.approx(100 * (1 - math.exp(-1)), rel=1e-3)
    s = _run(ActuatorCommand(brake_psi=500.0), 3.0, p, s)
    assert s.brake_psi == pytest.approx(150.0, abs=0.01)


def test_speed_settles_at_throttle_over_gain_and_brake_stops_without_reversing():
    p = PlantParams(speed_lag_s=0.5, max_accel_mps2=100.0)
    s = _run(ActuatorCommand(throttle=0.3), 5.0, p)
    assert s.speed_mps == pytest.approx(2.0, abs=0.01)  # 0.3 / 0.15
    s1 = step(PlantState(speed_mps=0.0), ActuatorCommand(throttle=0.15), 0.5, p)
    assert s1.speed_mps == pytest.approx(1 - math.exp(-1), rel=1e-6)  # one time constant
    stop = _run(ActuatorCommand(brake_psi=150.0), 3.0, p, s)
    assert stop.speed_mps == 0.0
    assert _run(ActuatorCommand(brake_psi=150.0), 1.0, p, stop).speed_mps == 0.0


def test_acceleration_limits():
    p = PlantParams(speed_lag_s=0.01, max_accel_mps2=2.0, max_decel_mps2=3.0)
    s = _run(ActuatorCommand(throttle=0.8), 1.0, p)
    assert s.speed_mps == pytest.approx(2.0, abs=0.01)
    s = _run(ActuatorCommand(), 0.5, p, s)
    assert s.speed_mps == pytest.approx(0.5, abs=0.01)


def test_closed_loop_with_the_mcs_law_reaches_the_asked_speed():
    p = PlantParams()
    s = PlantState()
    for _ in range(10000):  # 10 s at 1 ms
        s = step(s, mcs_command(0.0, 3.0, s.speed_mps, p), 0.001, p)
    assert s.speed_mps == pytest.approx(3.0, abs=0.05)
    for _ in range(5000):  # asked to stop from 3 m/s: err = -3 -> brakes, then coasts under 1.5 m/s
        s = step(s, mcs_command(0.0, 0.0, s.speed_mps, p), 0.001, p)
    assert s.speed_mps < 0.1


def test_from_vehicle_file():
    vehicle = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    p = PlantParams.from_vehicle(vehicle)
    assert p.steer_rate_max_deg_s == vehicle.actuators.steer_rate_max_deg_s
    assert p.max_steer_shaft_deg == 55.0


def test_zero_or_negative_dt_changes_nothing():
    s = PlantState(steer_deg=3.0)
    assert step(s, ActuatorCommand(steer_deg=10), 0.0, PlantParams()) == s


def test_bicycle_step_drives_the_circle_of_the_steer_angle():
    from av4ev_cli.plant import bicycle_step

    wheelbase, ratio, shaft_deg, v = 1.04, 2.0, 20.0, 3.0
    radius = wheelbase / math.tan(math.radians(shaft_deg) / ratio)
    s = PlantState(steer_deg=shaft_deg, speed_mps=v)
    x = y = yaw = 0.0
    for _ in range(2000):  # 10 s at 5 ms
        x, y, yaw, rate = bicycle_step(x, y, yaw, s, s, 0.005, wheelbase, ratio)
        assert math.hypot(x, y - radius) == pytest.approx(radius, abs=1e-3)  # centre on the left (+y)
    assert rate == pytest.approx(v / radius) and yaw == pytest.approx(10.0 * v / radius)  # not wrapped


def test_emulator_and_simulator_move_the_same_kart():
    """The emulator's pose and sim.kart's come from the same plant.bicycle_step: the same steps give the
    same poses (the emulator wraps its yaw, so they differ in the last bits)."""
    from av4ev_cli.emulate.emulator import Emulator, EmulatorConfig
    from av4ev_cli.links.dbc import load_dbc
    from av4ev_cli.sim.kinematic_kart import KartState, SimKart

    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    params = PlantParams.from_vehicle(veh)
    sim = SimKart(veh, KartState(1.0, 2.0, 3.0))
    emu = Emulator(EmulatorConfig(params=params, start_pose=(1.0, 2.0, 3.0), wheelbase_m=veh.wheelbase_m,
                                  steering_ratio=veh.steering_ratio), load_dbc())
    sim.command(15.0, 2.5)
    for _ in range(400):
        before = sim.state.plant
        sim.step(0.01)
        emu.state = sim.state.plant
        emu._move(before, 0.01)
        x, y, yaw = emu.pose
        assert (x, y) == pytest.approx((sim.state.x_m, sim.state.y_m), abs=1e-9)  # the wrap: a few ulps
        assert yaw == pytest.approx(math.remainder(sim.state.yaw_rad, 2 * math.pi), abs=1e-12)
    assert sim.state.speed_mps > 2.0 and sim.state.yaw_rad > math.pi > 0 > emu.pose[2]  # past pi: wrapped
