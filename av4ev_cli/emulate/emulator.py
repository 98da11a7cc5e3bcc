"""The software kart: an MCS on a serial pty, the subsystems on a CAN bus, and an SLCAN adapter pty.

One loop (a few ms per tick) runs everything, as the firmware's ECUs would:

* the MCS reads the laptop's 25-byte commands (links/mcs_protocol), keeps acting on the last one
  (there is no serial timeout: the remote kill switch is the safety net), turns it into 0x100
  at 20 Hz through the speed law (plant.mcs_command) with the speed it hears on 0x101, and
  sends ``info`` (measured) at 20 Hz and ``cmmd`` (desired) at 10 Hz over serial;
* the subsystems act on the last 0x100 they heard (from the MCS, or from a laptop on the
  SLCAN adapter in ``--direct`` self-tests), step the one plant (plant.py) and send their
  feedback 0x101-0x104 at 5 Hz, quantised as the firmware does;
* faults: silence IDs, error frames at a rate (in-process bus only), corrupt serial bytes;
* the pose sensors (optional): a GNSS receiver (NMEA out, RTCM corrections in: emulate/rtcm_in.py)
  and a BNO055, each on its own pty, at the rear axle's pose (plant.bicycle_step).

The CAN bus is python-can's virtual bus in this process; the SLCAN adapter bridges it to a pty.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import math
import os
import random
import struct
import termios
import threading
import time
import tty
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.emulate.bno055_emulator import Bno055Emulator
from av4ev_cli.emulate.rtcm_in import RtcmInput, RtcmInStats
from av4ev_cli.emulate.slcan import SlcanAdapter
from av4ev_cli.geo import Origin
from av4ev_cli.links import mcs_protocol
from av4ev_cli.links.dbc import (
    EBS_FEEDBACK_ID,
    MCS_COMMAND_ID,
    SBWS_HW_FEEDBACK_ID,
    SBWS_RW_FEEDBACK_ID,
    TBWS_FEEDBACK_ID,
    BusSpec,
)
from av4ev_cli.plant import ActuatorCommand, PlantParams, PlantState, bicycle_step, clamp, mcs_command, step

TICK_S = 0.002
COMMAND_PERIOD_S = 0.05  # 0x100: the firmware's timer gives 20 Hz
FEEDBACK_PERIOD_S = 0.2  # 0x101-0x104: 5 Hz
INFO_PERIOD_S = 0.05  # serial "info", ~20 Hz
CMMD_PERIOD_S = 0.1  # serial "cmmd", 10 Hz
GNSS_PERIOD_S = 0.1  # GGA/RMC/GST (+ HDT or HRP), 10 Hz
GNSS_FIXES = ("fixed", "float", "none", "rtcm")
FEEDBACK_IDS = (TBWS_FEEDBACK_ID, EBS_FEEDBACK_ID, SBWS_RW_FEEDBACK_ID, SBWS_HW_FEEDBACK_ID)
# SocketCAN error classes (linux/can/error.h), the convention python-can's error frames follow
ERR_CRTL, ERR_PROT, ERR_ACK, ERR_BUSOFF = 0x04, 0x08, 0x20, 0x40
CRTL_RX_PASSIVE, CRTL_TX_PASSIVE = 0x10, 0x20
_ERROR_CYCLE = ((ERR_ACK, 0), (ERR_PROT, 0), (ERR_CRTL, CRTL_TX_PASSIVE), (ERR_BUSOFF, 0))


@dataclass
class EmulatorConfig:
    """What to emulate; rates in Hz, probabilities 0..1."""

    params: PlantParams = field(default_factory=PlantParams)
    channel: str = ""  # python-can virtual channel; "" makes a unique one
    mcs_pty: bool = True
    slcan_pty: bool = True
    silence: frozenset[int] = frozenset()
    error_frames_hz: float = 0.0
    corrupt_serial: float = 0.0
    seed: int | None = None
    # the pose sensors (off by default): a GNSS receiver and a BNO055 IMU, each on its own pty
    gnss_pty: bool = False
    imu_pty: bool = False
    origin: Origin | None = None  # WGS84 of the local frame's (0, 0); needed with gnss_pty
    projection: str = "enu"
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rear-axle x, y (m, ENU) and yaw (rad, CCW from east)
    wheelbase_m: float = 1.04
    steering_ratio: float = 2.0
    antenna_m: tuple[float, float] = (0.0, 0.0)  # main antenna (x, y) in the vehicle frame
    heading_offset_deg: float = 0.0  # dual-antenna baseline yaw vs vehicle x (the vehicle file's)
    gnss_heading: str = "hdt"  # also send "hdt", "hrp" or "none"
    imu_heading_offset_deg: float = 137.0  # the BNO055's arbitrary zero in IMU mode
    # the receiver's solution: "fixed" (RTK fixed), "float" (RTK float), "none", or "rtcm": it follows the
    # corrections written to its pty, RTK fixed while the last good frame is at most rtcm_fixed_age_s old,
    # RTK float up to rtcm_float_age_s, else a plain GPS fix
    gnss_fix: str = "fixed"
    rtcm_fixed_age_s: float = 5.0
    rtcm_float_age_s: float = 30.0


@dataclass
class EmulatorStats:
    commands: int = 0  # serial commands decoded
    frames_sent: dict[int, int] = field(default_factory=dict)
    error_frames: int = 0
    serial_bytes_out: int = 0
    serial_bytes_corrupted: int = 0
    serial_bytes_dropped: int = 0  # the pty was full (no one reading)
    rtcm: RtcmInStats = field(default_factory=RtcmInStats)  # the GNSS pty's input (refreshed each epoch)


MAX_BACKLOG = 700  # bytes waiting unread on a pty (~20 reports): older ones are thrown away


def drop_backlog(slave_fd: int, limit: int = MAX_BACKLOG) -> int:
    """Throw away what no one has read from a pty once more than ``limit`` bytes wait; returns bytes dropped.

    A UART with no reader loses its bytes; without this a late client would first read
    seconds-old reports.
    """
    try:
        n = struct.unpack("i", fcntl.ioctl(slave_fd, termios.FIONREAD, b"\0\0\0\0"))[0]
    except OSError:
        return 0
    if n <= limit:
        return 0
    with contextlib.suppress(OSError, termios.error):
        termios.tcflush(slave_fd, termios.TCIFLUSH)
    return n


def pose_sensors(track: Any, vehicle: Any, gnss: bool, imu: bool, gnss_heading: str = "hdt",
                 imu_heading_offset_deg: float = 137.0) -> dict[str, Any]:
    """EmulatorConfig fields for the GNSS and IMU ptys: the track's origin, the kart on its start line
    (the first centre-line point, facing along the line) and the vehicle's geometry and antenna."""
    xy = track.xy_m
    yaw = math.atan2(float(xy[1, 1] - xy[0, 1]), float(xy[1, 0] - xy[0, 0]))
    kw: dict[str, Any] = {"gnss_pty": gnss, "imu_pty": imu, "start_pose": (float(xy[0, 0]), float(xy[0, 1]), yaw),
                          "wheelbase_m": vehicle.wheelbase_m, "steering_ratio": vehicle.steering_ratio,
                          "antenna_m": (vehicle.gnss.antenna_x_m, vehicle.gnss.antenna_y_m),
                          "heading_offset_deg": vehicle.gnss.heading_offset_deg, "gnss_heading": gnss_heading,
                          "imu_heading_offset_deg": imu_heading_offset_deg}
    if gnss:
        kw["origin"] = track.require_origin("the emulated GNSS receiver")
        kw["projection"] = track.projection
    return kw


def _open_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


class Emulator:
    """The kart. ``start()``, then ``tick()`` repeatedly (or ``run()``), then ``close()``."""

    def __init__(self, cfg: EmulatorConfig, dbc: BusSpec) -> None:
        self.cfg = cfg
        self.dbc = dbc
        self.channel = cfg.channel or f"av4ev-emulate-{uuid.uuid4().hex[:8]}"
        self.stats = EmulatorStats()
        self.state = PlantState()
        self.command = mcs_protocol.Command(0.0, 0.0)  # the MCS's last serial command
        self.actuators = ActuatorCommand()  # the subsystems' last 0x100
        self.v_meas_mps = 0.0  # what the MCS last heard on 0x101
        self.steer_meas_deg = 0.0  # and on 0x103
        self._decoder = mcs_protocol.CommandDecoder()
        self._reports = mcs_protocol.ReportEncoder(stale=True)
        self._rng = random.Random(cfg.seed)
        self._fds: list[int] = []
        self.mcs_port: str | None = None
        self.slcan_port: str | None = None
        self._mcs_fd: int | None = None
        self._mcs_slave: int | None = None
        self.slcan: SlcanAdapter | None = None
        self._buses: list[Any] = []
        self._t0 = 0.0
        self._next: dict[str, float] = {}
        self._closed = False
        x0, y0, yaw0 = cfg.start_pose
        self.pose = [float(x0), float(y0), float(yaw0)]  # rear axle, local ENU (m, m, rad)
        self.yaw_rate_radps = 0.0
        self.gnss_port: str | None = None
        self.imu_port: str | None = None
        self.gnss_silent = False  # a receiver that stops talking (tests of the watchdog)
        self.gnss_epochs = 0
        self.gnss_truth: tuple[float, float, float] | None = None  # rear-axle pose at the last epoch sent
        self._gnss_fd: int | None = None
        self._gnss_slave: int | None = None
        self._gnss: Any = None
        self._rtcm_in: RtcmInput | None = None
        self._imu_fd: int | None = None
        self.imu = Bno055Emulator(cfg.imu_heading_offset_deg)

    # --- life cycle ---------------------------------------------------------
    def start(self) -> None:
        import can

        def bus() -> Any:
            b = can.Bus(interface="virtual", channel=self.channel, receive_own_messages=False)
            self._buses.append(b)
            return b

        self.mcs_bus, self.nodes_bus = bus(), bus()
        if self.cfg.mcs_pty:
            master, slave, self.mcs_port = _open_pty()
            self._mcs_fd, self._mcs_slave = master, slave
            self._fds += [master, slave]
        if self.cfg.slcan_pty:
            master, slave, self.slcan_port = _open_pty()
            self._fds += [master, slave]
            self.slcan = SlcanAdapter(master, bus(), bus_bitrate=self.dbc.bitrate or 50000,
                                      flush=functools.partial(drop_backlog, slave))
        if self.cfg.gnss_pty:
            if self.cfg.origin is None:
                raise ValueError("the emulated GNSS receiver needs the local frame's origin")
            if self.cfg.gnss_fix not in GNSS_FIXES:
                raise ValueError(f"gnss_fix must be one of {', '.join(GNSS_FIXES)}, got {self.cfg.gnss_fix!r}")
            if not 0.0 < self.cfg.rtcm_fixed_age_s <= self.cfg.rtcm_float_age_s:
                raise ValueError("the RTCM ages must be 0 < rtcm_fixed_age_s <= rtcm_float_age_s")
            import datetime as dt

            from av4ev_cli.gnss.receiver_model import GnssSensor

            master, slave, self.gnss_port = _open_pty()
            self._gnss_fd, self._gnss_slave = master, slave
            self._fds += [master, slave]
            self._gnss = GnssSensor(self.cfg.origin, self.cfg.projection,  # type: ignore[arg-type]
                                    seed=self.cfg.seed or 0, start=dt.datetime.now(dt.UTC))
            self._rtcm_in = RtcmInput(master)
            self._rtcm_in.start()
        if self.cfg.imu_pty:
            master, slave, self.imu_port = _open_pty()
            self._imu_fd = master
            self._fds += [master, slave]
        self._t0 = time.monotonic()
        t = self._t0
        # independent ECUs: the feedback nodes start at different phases
        self._next = {"cmd": t, "info": t + 0.01, "cmmd": t + 0.03, "err": t, "gnss": t + 0.02}
        for i, fid in enumerate(FEEDBACK_IDS):
            self._next[f"fb{fid}"] = t + 0.013 * (i + 1)
        self._last_step = t

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._rtcm_in is not None:  # before its fd is closed
            self._rtcm_in.close()
            self.stats.rtcm = self._rtcm_in.snapshot()
        for b in self._buses:
            with contextlib.suppress(Exception):
                b.shutdown()
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)

    def run(self, stop: threading.Event | None = None, duration_s: float | None = None) -> None:
        """Tick until ``stop`` is set or ``duration_s`` has passed (KeyboardInterrupt passes through)."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not (stop is not None and stop.is_set()) and (end is None or time.monotonic() < end):
            if self._closed:  # closed from another thread: the kart is gone
                return
            self.tick()
            time.sleep(TICK_S)

    # --- one tick ------------------------------------------------------------
    def tick(self, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        self._read_serial()
        self._mcs_hears()
        self._nodes_hear()
        dt = now - self._last_step
        if dt > 0:
            before = self.state
            self.state = step(self.state, self.actuators, min(dt, 0.1), self.cfg.params)
            self._move(before, min(dt, 0.1))
            self._last_step = now
        self._serve_imu()
        if self._gnss is not None and self._due("gnss", now, GNSS_PERIOD_S):
            self._send_gnss(now)
        if self._due("cmd", now, COMMAND_PERIOD_S):
            self._send_command()
        for fid in FEEDBACK_IDS:
            if self._due(f"fb{fid}", now, FEEDBACK_PERIOD_S):
                self._send_feedback(fid)
        if self._due("info", now, INFO_PERIOD_S):
            self._report("info")
        if self._due("cmmd", now, CMMD_PERIOD_S):
            self._report("cmmd")
        if self.cfg.error_frames_hz > 0 and self._due("err", now, 1.0 / self.cfg.error_frames_hz):
            self._send_error_frame()
        if self.slcan is not None:
            self.slcan.poll()

    def _due(self, key: str, now: float, period: float) -> bool:
        t = self._next[key]
        if now < t:
            return False
        self._next[key] = t + period if now - t < period else now + period  # no burst after a stall
        return True

    # --- the pose and its sensors --------------------------------------------
    def _move(self, before: PlantState, dt_s: float) -> None:
        """The rear axle along the plant's kinematic bicycle over the step; the yaw wrapped to [-pi, pi]."""
        x, y, yaw = self.pose
        x, y, yaw, self.yaw_rate_radps = bicycle_step(x, y, yaw, before, self.state, dt_s, self.cfg.wheelbase_m,
                                                      self.cfg.steering_ratio)
        self.pose = [x, y, math.atan2(math.sin(yaw), math.cos(yaw))]

    def rtcm_stats(self) -> RtcmInStats:
        """What the GNSS receiver has heard on its input so far (also kept in ``stats.rtcm``)."""
        if self._rtcm_in is not None and not self._closed:
            self.stats.rtcm = self._rtcm_in.snapshot()
        return self.stats.rtcm

    def _solution(self, now: float, heard: RtcmInStats) -> tuple[str, float | None, int | None]:
        """The receiver's solution ("fixed", "float", "gps" or "none") and the GGA's differential age (s)
        and station id, from ``gnss_fix`` and the age of the last good RTCM frame ``heard``."""
        last = heard.framing.last_frame_mono
        age = None if last is None else max(0.0, now - last)
        sid = None if age is None else heard.station_id or 0
        mode = self.cfg.gnss_fix
        if mode == "rtcm":
            mode = ("fixed" if age is not None and age <= self.cfg.rtcm_fixed_age_s else
                    "float" if age is not None and age <= self.cfg.rtcm_float_age_s else "gps")
        return mode, age, sid

    def _serve_imu(self) -> None:
        if self._imu_fd is None:
            return
        self.imu.yaw_rad, self.imu.yaw_rate_radps = self.pose[2], self.yaw_rate_radps
        try:
            data = os.read(self._imu_fd, 4096)
        except OSError:  # nothing waiting (EAGAIN), or the laptop side is closed (EIO)
            return
        answer = self.imu.feed(data)
        if answer:
            with contextlib.suppress(OSError):
                os.write(self._imu_fd, answer)

    def _send_gnss(self, now: float) -> None:
        """One epoch of the receiver at the main antenna, with the dual-antenna heading."""
        import numpy as np

        from av4ev_cli.gnss import heading

        if self.gnss_silent or self._gnss_fd is None:
            return
        x, y, yaw = self.pose
        ax, ay = self.cfg.antenna_m
        c, s = math.cos(yaw), math.sin(yaw)
        speed = abs(self.state.speed_mps)
        course = (90.0 - math.degrees(yaw)) % 360.0
        if self._rtcm_in is not None:
            self.stats.rtcm = self._rtcm_in.snapshot()
        mode, age, sid = self._solution(now, self.stats.rtcm)
        if mode == "none":  # no solution: the empty GGA/RMC a receiver sends
            import datetime as dt

            from av4ev_cli.gnss import nmea_write
            from av4ev_cli.gnss.fix import FixQuality

            when = self._gnss.start + dt.timedelta(seconds=round(now - self._t0, 3))
            data = nmea_write.epoch(when, None, None, 0.0, FixQuality.NONE, sats=4, hdop=9.9, diff_age_s=age,
                                    station_id=sid)
        else:
            _, data = next(iter(self._gnss.epochs(np.array([now - self._t0]), np.array([x + ax * c - ay * s]),
                                                  np.array([y + ax * s + ay * c]), speed_mps=speed,
                                                  course_deg=course, is_float=mode == "float", gps=mode == "gps",
                                                  diff_age_s=age, station_id=sid)))
        hd = heading.heading_from_yaw(yaw, self.cfg.heading_offset_deg)
        if self.cfg.gnss_heading == "hdt":
            data += (heading.hdt(hd) + "\r\n").encode("ascii")
        elif self.cfg.gnss_heading == "hrp":
            data += (heading.hrp(hd) + "\r\n").encode("ascii")
        if self._gnss_slave is not None:
            drop_backlog(self._gnss_slave, 4000)
        with contextlib.suppress(OSError):
            os.write(self._gnss_fd, data)
            self.gnss_epochs += 1
            self.gnss_truth = (x, y, yaw)

    # --- the MCS ------------------------------------------------------------
    def _read_serial(self) -> None:
        if self._mcs_fd is None:
            return
        while True:
            try:
                data = os.read(self._mcs_fd, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # EIO: the laptop side is closed
                return
            if not data:
                return
            for cmd in self._decoder.feed(data):
                self.command = cmd
                self.stats.commands += 1

    def _mcs_hears(self) -> None:
        while (msg := self.mcs_bus.recv(0.0)) is not None:
            if msg.is_error_frame or msg.arbitration_id not in (TBWS_FEEDBACK_ID, SBWS_RW_FEEDBACK_ID):
                continue  # the MCS acts on these two only: decode nothing else
            sig = self.dbc.decode(msg.arbitration_id, bytes(msg.data))
            if sig is None:
                continue
            if msg.arbitration_id == TBWS_FEEDBACK_ID:
                self.v_meas_mps = float(sig["Speed"])
            elif msg.arbitration_id == SBWS_RW_FEEDBACK_ID:
                self.steer_meas_deg = float(sig["SteerShaftAngle"])

    def _send_command(self) -> None:
        if MCS_COMMAND_ID in self.cfg.silence:
            return
        c = mcs_command(self.command.steer_deg, self.command.speed_mps, self.v_meas_mps, self.cfg.params)
        signals = {"SteerCmd": math.floor(clamp(c.steer_deg, -55, 55) + 55) - 55, "BrakeCmd": int(c.brake_psi),
                   "ThrottleCmd": int(round(100 * c.throttle)), "Direction": 1 if c.forward else 0}
        self._send(self.mcs_bus, MCS_COMMAND_ID, signals)

    def _report(self, kind: mcs_protocol.ReportKind) -> None:
        if self._mcs_fd is None:
            return
        if kind == "info":
            steer_rad, speed = math.radians(self.steer_meas_deg), self.v_meas_mps
        else:
            steer_rad, speed = math.radians(self.command.steer_deg), self.command.speed_mps
        data = bytearray(self._reports.encode(steer_rad, speed, kind))
        p = self.cfg.corrupt_serial
        if p > 0:
            for i in range(len(data)):
                if self._rng.random() < p:
                    data[i] = self._rng.randrange(256)
                    self.stats.serial_bytes_corrupted += 1
        if self._mcs_slave is not None:
            self.stats.serial_bytes_dropped += drop_backlog(self._mcs_slave)
        try:
            n = os.write(self._mcs_fd, bytes(data))
            self.stats.serial_bytes_out += n
            self.stats.serial_bytes_dropped += len(data) - n
        except (BlockingIOError, InterruptedError, OSError):
            self.stats.serial_bytes_dropped += len(data)

    # --- the subsystems ---------------------------------------------------------
    def _nodes_hear(self) -> None:
        while (msg := self.nodes_bus.recv(0.0)) is not None:
            if msg.is_error_frame or msg.arbitration_id != MCS_COMMAND_ID:
                continue
            sig = self.dbc.decode(MCS_COMMAND_ID, bytes(msg.data))
            if sig is None:
                continue  # a wrong length: the ECUs ignore it
            self.actuators = ActuatorCommand(steer_deg=float(sig["SteerCmd"]), brake_psi=float(sig["BrakeCmd"]),
                                             throttle=float(sig["ThrottleCmd"]) / 100.0,
                                             forward=int(sig["Direction"]) == 1)

    def _send_feedback(self, fid: int) -> None:
        if fid in self.cfg.silence:
            return
        s = self.state
        if fid == TBWS_FEEDBACK_ID:
            signals: dict[str, float] = {"Speed": min(255, int(abs(s.speed_mps) * 10)) / 10}
        elif fid == EBS_FEEDBACK_ID:
            signals = {"BrakePressure": min(255, int(s.brake_psi))}
        elif fid == SBWS_RW_FEEDBACK_ID:
            signals = {"SteerShaftAngle": int(clamp(s.steer_deg, -55, 55) + 55) - 55}  # (int)(deg + 55)
        else:
            signals = {"HandWheelAngle": 55 - int(clamp(-s.steer_deg + 55, 0, 110))}  # byte = -deg + 55
        self._send(self.nodes_bus, fid, signals)

    def _send(self, bus: Any, fid: int, signals: Mapping[str, float]) -> None:
        import can

        data = self.dbc.encode(fid, signals)
        bus.send(can.Message(arbitration_id=fid, is_extended_id=False, data=data))
        self.stats.frames_sent[fid] = self.stats.frames_sent.get(fid, 0) + 1

    def _send_error_frame(self) -> None:
        import can

        cls, ctrl = _ERROR_CYCLE[self.stats.error_frames % len(_ERROR_CYCLE)]
        data = bytearray(8)
        data[1] = ctrl
        self.nodes_bus.send(can.Message(arbitration_id=cls, is_error_frame=True, is_extended_id=False, dlc=8,
                                        data=bytes(data)))
        self.stats.error_frames += 1
