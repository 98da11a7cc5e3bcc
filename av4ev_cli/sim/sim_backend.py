"""The simulator as a drive backend (:class:`av4ev_cli.drive.backend.Backend`): ``advance(t)`` runs the kart
to t and returns the sensor samples taken on the way, in time order; ``send`` is the serial command to the
simulated MCS; ``truth()`` the kart's true pose. :func:`make_sim_backend` builds it for a run, standing on
the race line just past the start/finish line.

Rates: GNSS ``gnss_rate_hz``, IMU ``imu_rate_hz``, MCS feedback ``mcs_rate_hz`` (the sensor models of
``sim``), camera the drive config's ``camera.rate_hz`` (only when the mode needs it). Times are whole microseconds, so runs repeat exactly
for a seed. Faults (:mod:`av4ev_cli.sim.faults`) remove or spoil samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.drive_config import CameraConfig, DriveConfig, SimConfig
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback, Sample
from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.sim.faults import Faults
from av4ev_cli.sim.kinematic_kart import KartState, SimKart
from av4ev_cli.sim.sensors import SensorModels
from av4ev_cli.sim.sim_camera import SimCamera
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle

US = 1_000_000
MAX_STEP_US = 5_000  # physics sub-step


@dataclass
class _Clock:
    period_us: int
    next_us: int = 0


class SimBackend(Backend):
    """A simulated kart with its sensors."""

    name = "sim"
    has_ground_truth = True
    needs: tuple[str, ...] = ()
    end_s: float | None = None
    armed = True  # the simulated MCS takes every command

    def __init__(self, vehicle: Vehicle, start: KartState, cfg: SimConfig, seed: int, faults: Faults,
                 camera: SimCamera | None = None, camera_rate_hz: float = CameraConfig().rate_hz) -> None:
        self.vehicle = vehicle
        self.kart = SimKart(vehicle, start)
        self.cfg = cfg
        self.sensors = SensorModels(cfg, seed)
        self.faults = faults
        self.camera = camera
        self.t_us = 0
        self.clocks = {"imu": _Clock(round(US / cfg.imu_rate_hz)), "gnss": _Clock(round(US / cfg.gnss_rate_hz)),
                       "mcs": _Clock(round(US / cfg.mcs_rate_hz))}
        if camera is not None:
            self.clocks["camera"] = _Clock(round(US / camera_rate_hz))
        self.lever = (vehicle.gnss.antenna_x_m, vehicle.gnss.antenna_y_m)
        self.sent = 0  # commands received (for tests and the summary)
        self._latency_us = round(cfg.camera_latency_s * US)
        self._pending: list[tuple[int, CameraFrame]] = []  # (delivery time, frame) of frames in flight

    @property
    def t_s(self) -> float:
        return self.t_us / US

    def truth(self) -> KartState:
        return self.kart.state

    def send(self, steer_deg: float, speed_mps: float) -> None:
        self.kart.command(steer_deg, speed_mps)
        self.sent += 1

    def stop(self, steer_deg: float) -> None:
        self.send(steer_deg, 0.0)

    def disarm(self) -> None:
        pass

    def _physics_to(self, t_us: int) -> None:
        while self.t_us < t_us:
            d = min(MAX_STEP_US, t_us - self.t_us)
            self.kart.step(d / US)
            self.t_us += d

    def advance(self, t_s: float) -> list[Sample]:
        """Run to ``t_s`` (s); the samples taken in (previous t, t_s] (at 0 too on the first call)."""
        end = round(t_s * US)
        out: list[Sample] = []
        while True:
            name, clock = min(self.clocks.items(), key=lambda kv: (kv[1].next_us, kv[0]))
            if clock.next_us > end:
                break
            self._physics_to(clock.next_us)
            s = self._sample(name, clock.next_us / US)
            if isinstance(s, CameraFrame) and self._latency_us > 0:
                self._pending.append((clock.next_us + self._latency_us, s))
            elif s is not None:
                out.append(s)
            clock.next_us += clock.period_us
        self._physics_to(end)
        if self._pending:
            ready = [f for due, f in self._pending if due <= end]
            self._pending = [(due, f) for due, f in self._pending if due > end]
            out.extend(ready)
        return out

    def _sample(self, name: str, t: float) -> Sample | None:
        st = self.kart.state
        f = self.faults
        nan = f.active("sensor-nan", t)
        if name == "gnss":
            if f.active("gnss-dropout", t):
                return None
            c, s = math.cos(st.yaw_rad), math.sin(st.yaw_rad)
            ax, ay = self.lever
            fix = self.sensors.gnss(t, st.x_m + ax * c - ay * s, st.y_m + ax * s + ay * c,
                                    is_float=f.active("gnss-float", t))
            return GnssFix(t, math.nan, math.nan, fix.sigma_m, fix.quality) if nan else fix
        if name == "imu":
            imu = self.sensors.imu(t, st.yaw_rad, self.kart.yaw_rate_radps, f.imu_bias_rad(t))
            return ImuSample(t, math.nan, math.nan) if nan else imu
        if name == "mcs":
            if f.active("mcs-silent", t):
                return None
            v = math.nan if nan else self.sensors.wheel(st.speed_mps)
            return McsFeedback(t, v, st.plant.steer_deg)
        if name == "camera" and self.camera is not None:
            if f.active("camera-freeze", t):
                return None
            return CameraFrame(t, self.camera.frame(st.x_m, st.y_m, st.yaw_rad))
        return None

    def close(self) -> None:
        pass


def start_pose(track: Track, line: RaceLine, offset_m: float) -> KartState:
    """Standing on the race line ``offset_m`` past the start/finish line, along the line."""
    s = track.s_m
    i = int(np.searchsorted(s, offset_m % track.length_m))
    i = min(i, track.n_points - 1)
    j = line.nearest(*track.xy_m[i])
    k = (j + 1) % line.n if line.closed else min(j + 1, line.n - 1)
    a, b = line.xy_m[j], line.xy_m[k]
    return KartState(float(a[0]), float(a[1]), math.atan2(b[1] - a[1], b[0] - a[0]))


_PERCEPTIONS: dict[tuple[str, tuple[int, int]], Any] = {}  # the last perception pipeline built (it keeps no state)


def make_sim_backend(mode: str, track: Track, line: RaceLine, vehicle: Vehicle, cal: BevCalibration | None,
                     cfg: DriveConfig, seed: int, faults: Faults) -> tuple[SimBackend, Any]:
    """The simulator backend for a mode (the camera only for reactive) and the perception pipeline."""
    camera = perception = None
    sc, size = cfg.sim, (cfg.camera.width_px, cfg.camera.height_px)
    if mode == "reactive":
        from av4ev_cli.perception.pipeline import Perception

        assert cal is not None
        camera = SimCamera(cal, track, *size, sc.camera_noise_sigma, seed)
        key = (cal.model_dump_json(), size)
        if key not in _PERCEPTIONS:  # a campaign's worker runs many seeds with one calibration: build it once
            _PERCEPTIONS.clear()
            _PERCEPTIONS[key] = Perception(cal, *size)
        perception = _PERCEPTIONS[key]
    backend = SimBackend(vehicle, start_pose(track, line, sc.start_offset_m), sc, seed, faults, camera,
                         cfg.camera.rate_hz)
    return backend, perception
