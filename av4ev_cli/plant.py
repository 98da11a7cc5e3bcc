"""The kart's actuators and the MCS speed law: one pure, stepping model in SI units.

The emulator (``av4ev emulate``) and the driving simulator both run this module.

* :func:`mcs_speed_law` is the MCS firmware's law (2023 Purdue firmware): the serial link carries a
  steer angle and a desired speed, and the MCS turns the speed error ``err = v_des - v_meas`` into
  ``brake = (-err - 1.5) * 75`` psi when ``err < -1.5`` m/s (clamped to 150), and
  ``throttle = 0.15 * err + 0.15 * v_des`` clamped to 0..0.8.
* :func:`step` advances the subsystems by ``dt_s`` under one 0x100 command:
  the steering shaft follows the (clamped) command through a first-order lag with a slew-rate
  limit; the brake pressure follows its command through a first-order lag; the speed tends to
  ``throttle * throttle_gain_mps`` (the feed-forward 0.15 * v_des means 15% holds 1 m/s, so the
  gain is 1 / 0.15) through a first-order lag, limited by the acceleration limits, minus a brake
  deceleration of ``max_decel_mps2`` at 150 psi, never pushing the kart backwards.

* :func:`bicycle_step` moves the rear axle along a kinematic bicycle over one such step
  (road-wheel angle = shaft angle / steering ratio, the mean speed and shaft angle over the step).

The time constants are the vehicle file's ``actuators`` block (estimates); nothing here reads files.
Angles: degrees of steering-shaft angle, positive left. Speed: m/s along vehicle x, negative in reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from av4ev_cli.vehicle import Vehicle

BRAKE_DEADBAND_MPS = 1.5  # the MCS brakes only when the kart is this much faster than asked
BRAKE_GAIN_PSI_PER_MPS = 75.0
MAX_BRAKE_PSI = 150.0
THROTTLE_ERR_GAIN = 0.15  # per m/s of speed error
THROTTLE_FF_GAIN = 0.15  # per m/s of desired speed: 15 % holds 1 m/s
MAX_THROTTLE = 0.8


@dataclass(frozen=True)
class PlantParams:
    """Actuator and drivetrain constants (SI; shaft angles in degrees)."""

    steer_rate_max_deg_s: float = 180.0
    steer_lag_s: float = 0.08
    brake_build_up_s: float = 0.2
    speed_lag_s: float = 0.5
    max_steer_shaft_deg: float = 55.0
    max_accel_mps2: float = 3.0
    max_decel_mps2: float = 3.0
    throttle_gain_mps: float = 1.0 / THROTTLE_FF_GAIN  # steady-state speed at full throttle
    max_brake_psi: float = MAX_BRAKE_PSI

    @classmethod
    def from_vehicle(cls, v: Vehicle) -> PlantParams:
        """The constants of a vehicle file (its ``actuators`` block and limits)."""
        a = v.actuators
        return cls(steer_rate_max_deg_s=a.steer_rate_max_deg_s, steer_lag_s=a.steer_lag_s,
                   brake_build_up_s=a.brake_build_up_s, speed_lag_s=a.speed_lag_s,
                   max_steer_shaft_deg=v.max_steer_shaft_deg, max_accel_mps2=v.max_accel_mps2,
                   max_decel_mps2=v.max_decel_mps2)


@dataclass(frozen=True)
class ActuatorCommand:
    """What one 0x100 frame asks: shaft angle (deg), brake (psi), throttle (0..1), direction."""

    steer_deg: float = 0.0
    brake_psi: float = 0.0
    throttle: float = 0.0
    forward: bool = True


@dataclass(frozen=True)
class PlantState:
    """The subsystems' state: shaft angle (deg), brake pressure (psi), speed (m/s), time (s)."""

    steer_deg: float = 0.0
    brake_psi: float = 0.0
    speed_mps: float = 0.0
    time_s: float = 0.0


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def mcs_speed_law(v_des_mps: float, v_meas_mps: float) -> tuple[float, float]:
    """(throttle 0..0.8, brake psi 0..150) the MCS sends for a desired and a measured speed (m/s)."""
    err = v_des_mps - v_meas_mps
    brake = clamp((-err - BRAKE_DEADBAND_MPS) * BRAKE_GAIN_PSI_PER_MPS, 0.0, MAX_BRAKE_PSI) if err < -BRAKE_DEADBAND_MPS else 0.0
    throttle = clamp(THROTTLE_ERR_GAIN * err + THROTTLE_FF_GAIN * v_des_mps, 0.0, MAX_THROTTLE)
    return throttle, brake


def _lag(x: float, target: float, tau_s: float, dt_s: float) -> float:
    """Exact first-order step of ``x`` toward ``target`` with time constant ``tau_s`` (0: jump)."""
    if tau_s <= 0.0:
        return target
    return target + (x - target) * math.exp(-dt_s / tau_s)


def step(state: PlantState, cmd: ActuatorCommand, dt_s: float, p: PlantParams) -> PlantState:
    """The state ``dt_s`` seconds later under ``cmd`` (held constant over the step)."""
    if not dt_s > 0.0:
        return state
    # steering: lag toward the clamped command, then the slew-rate limit
    target = clamp(cmd.steer_deg, -p.max_steer_shaft_deg, p.max_steer_shaft_deg)
    d = _lag(state.steer_deg, target, p.steer_lag_s, dt_s) - state.steer_deg
    lim = p.steer_rate_max_deg_s * dt_s
    steer = clamp(state.steer_deg + clamp(d, -lim, lim), -p.max_steer_shaft_deg, p.max_steer_shaft_deg)
    # brake pressure
    brake = clamp(_lag(state.brake_psi, clamp(cmd.brake_psi, 0.0, p.max_brake_psi), p.brake_build_up_s, dt_s),
                  0.0, p.max_brake_psi)
    # drivetrain: lag toward the throttle's steady-state speed, within the acceleration limits
    v = state.speed_mps
    v_target = clamp(cmd.throttle, 0.0, 1.0) * p.throttle_gain_mps * (1.0 if cmd.forward else -1.0)
    a_drive = (_lag(v, v_target, p.speed_lag_s, dt_s) - v) / dt_s
    sign = 1.0 if v > 0 else -1.0 if v < 0 else 0.0
    a_brake = (0.5 * (state.brake_psi + brake)) / p.max_brake_psi * p.max_decel_mps2  # mean pressure over the step
    # standing (sign 0): the brake holds the kart unless the drive overcomes it
    a = math.copysign(max(0.0, abs(a_drive) - a_brake), a_drive) if sign == 0.0 else a_drive - sign * a_brake
    a = clamp(a, -p.max_decel_mps2 if sign >= 0 else -p.max_accel_mps2, p.max_accel_mps2 if sign >= 0 else p.max_decel_mps2)
    v_new = v + a * dt_s
    if sign != 0.0 and v_new * sign < 0.0 and (a_brake > 0.0 or v_target * sign >= 0.0):
        v_new = 0.0  # braking or coasting stops the kart; it does not reverse it
    return PlantState(steer, brake, v_new, state.time_s + dt_s)  # (not dataclasses.replace: a hot path)


def mcs_command(steer_deg: float, v_des_mps: float, v_meas_mps: float, p: PlantParams) -> ActuatorCommand:
    """The 0x100 command the MCS derives from a serial command and the measured speed.

    A negative desired speed selects reverse, and the law runs on the magnitudes.
    """
    forward = v_des_mps >= 0.0
    throttle, brake = mcs_speed_law(abs(v_des_mps), abs(v_meas_mps))
    return ActuatorCommand(steer_deg=clamp(steer_deg, -p.max_steer_shaft_deg, p.max_steer_shaft_deg),
                           brake_psi=brake, throttle=throttle, forward=forward)


def bicycle_step(x_m: float, y_m: float, yaw_rad: float, before: PlantState, after: PlantState, dt_s: float,
                 wheelbase_m: float, steering_ratio: float) -> tuple[float, float, float, float]:
    """The rear axle's pose after a step of ``dt_s`` from ``before`` to ``after`` (see :func:`step`).

    Kinematic bicycle with the mean speed and the mean shaft angle over the step (road wheel = shaft /
    ``steering_ratio``), integrated at the mid-step yaw. Local ENU, yaw CCW from east (rad).
    Returns (x_m, y_m, yaw_rad, yaw_rate_radps); the yaw is not wrapped.
    """
    v = 0.5 * (before.speed_mps + after.speed_mps)
    wheel = math.radians(0.5 * (before.steer_deg + after.steer_deg)) / steering_ratio
    w = v * math.tan(wheel) / wheelbase_m
    mid = yaw_rad + 0.5 * w * dt_s
    return x_m + v * math.cos(mid) * dt_s, y_m + v * math.sin(mid) * dt_s, yaw_rad + w * dt_s, w
