"""The actuator self-test with the kart on a stand: serial path (through the MCS) or direct (0x100 from the laptop).

* Serial (default): commands go over the serial link to the MCS, the way autonomous mode drives the
  kart: a steering sweep, then (only if asked) a short speed command. A CAN adapter, if given, only
  listens; without one the MCS's ``info`` lines are the feedback. The brake cannot be tested this
  way: the MCS brakes only when the measured speed is 1.5 m/s above the command, never on a stand.
* Direct (a bench without the MCS): the laptop sends 0x100 itself at 20 Hz, after listening first
  and refusing if anyone else sends 0x100 (two senders of one ID corrupt the bus).

Both always end in neutral, after an error or Ctrl-C too: over serial steer 0 and speed 0 (no
brake at standstill), directly steer 0, throttle 0 and the brake applied.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.errors import WorkFailed
from av4ev_cli.links import mcs_serial
from av4ev_cli.links.dbc import (
    EBS_FEEDBACK_ID,
    MCS_COMMAND_ID,
    SBWS_HW_FEEDBACK_ID,
    SBWS_RW_FEEDBACK_ID,
    TBWS_FEEDBACK_ID,
    BusSpec,
)

SERIAL_PERIOD_S = 0.1  # commands to the MCS at 10 Hz
DIRECT_PERIOD_S = 0.05  # 0x100 at the firmware's 20 Hz
NEUTRAL_S = 0.5


@dataclass
class SelftestConfig:
    steer_deg: float = 20.0  # sweep amplitude, steering-shaft degrees
    hold_s: float = 1.5  # time at each sweep step (also the time allowed to get there)
    tol_deg: float = 3.0  # feedback within this of the command (the firmware truncates to 1 deg)
    throttle: bool = False
    speed_mps: float = 1.0  # serial path, with throttle
    throttle_pct: float = 10.0  # direct path, with throttle
    brake_psi: float = 50.0  # direct path: brake step and the brake left applied at the end
    listen_s: float = 0.6  # direct path: listen for another 0x100 sender first


@dataclass
class SubsystemResult:
    name: str
    result: str  # pass, fail, skipped
    detail: str

    def as_json(self) -> dict[str, str]:
        return {"name": self.name, "result": self.result, "detail": self.detail}


@dataclass
class _Seen:
    values: dict[int, dict[str, Any]] = field(default_factory=dict)
    times: dict[int, float] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)


class Feedback:
    """A python-can listener keeping the last decoded signals and time of every DBC frame."""

    def __init__(self, dbc: BusSpec) -> None:
        self.dbc = dbc
        self._seen = _Seen()
        self._lock = threading.Lock()

    def on_message_received(self, msg: Any) -> None:
        if msg.is_error_frame:
            return
        sig = self.dbc.decode(msg.arbitration_id, bytes(msg.data))
        if sig is None:
            return
        with self._lock:
            fid = msg.arbitration_id
            self._seen.values[fid] = sig
            self._seen.times[fid] = time.monotonic()
            self._seen.counts[fid] = self._seen.counts.get(fid, 0) + 1

    def __call__(self, msg: Any) -> None:
        self.on_message_received(msg)

    def on_error(self, exc: Exception) -> bool:
        return True

    def stop(self) -> None:
        pass

    def get(self, fid: int, key: str, max_age_s: float = 1.0) -> float | None:
        with self._lock:
            t = self._seen.times.get(fid)
            if t is None or time.monotonic() - t > max_age_s:
                return None
            v = self._seen.values[fid].get(key)
        return float(v) if isinstance(v, (int, float)) else None

    def count(self, fid: int) -> int:
        with self._lock:
            return self._seen.counts.get(fid, 0)


def _steer_check(name: str, samples: list[tuple[float, float | None]], tol: float) -> SubsystemResult:
    """samples: (commanded, measured at the end of the hold) per sweep step."""
    bad = [(c, m) for c, m in samples if m is None or abs(m - c) > tol]
    text = ", ".join(f"{c:+.0f}->{'none' if m is None else f'{m:+.1f}'}" for c, m in samples)
    if bad:
        return SubsystemResult(name, "fail", f"commanded->measured deg: {text} (tolerance ±{tol:g})")
    return SubsystemResult(name, "pass", f"commanded->measured deg: {text}")


def _feedback_check(fb: Feedback, dbc: BusSpec, ids: tuple[int, ...]) -> SubsystemResult:
    silent = [f"0x{f:03X} {dbc.by_id[f].name}" for f in ids if f in dbc.by_id and fb.count(f) == 0]
    if silent:
        return SubsystemResult("feedback", "fail", "never heard: " + ", ".join(silent))
    return SubsystemResult("feedback", "pass", "heard: " + ", ".join(f"0x{f:03X} x{fb.count(f)}" for f in ids))


def _hold(seconds: float, period: float, send: Callable[[], None], poll: Callable[[], None] | None = None) -> None:
    end = time.monotonic() + seconds
    while True:
        send()
        if poll is not None:
            poll()
        now = time.monotonic()
        if now >= end:
            return
        time.sleep(min(period, end - now))


def run_serial(ser: Any, fb: Feedback | None, dbc: BusSpec, cfg: SelftestConfig,
               say: Callable[[str], None]) -> list[SubsystemResult]:
    """The serial path: ``ser`` a pyserial port to the MCS, ``fb`` a listening CAN feedback (or None)."""
    dec = mcs_serial.ReportDecoder()
    info: dict[str, float] = {}

    def poll() -> None:
        try:
            data = ser.read(4096)
        except Exception as exc:  # pyserial's SerialException: the adapter went away
            raise WorkFailed(f"serial port failed: {exc}") from None
        for r in dec.feed(data or b""):
            if r.kind == "info":
                info["steer_deg"], info["speed_mps"], info["t"] = math.degrees(r.steer_rad), r.speed_mps, time.monotonic()

    state = {"steer": 0.0, "speed": 0.0}

    def send() -> None:
        try:
            ser.write(mcs_serial.encode_command(state["steer"], state["speed"]))
        except Exception as exc:
            raise WorkFailed(f"serial port failed: {exc}") from None

    results: list[SubsystemResult] = []
    try:
        samples_can: list[tuple[float, float | None]] = []
        samples_info: list[tuple[float, float | None]] = []
        for target in (0.0, cfg.steer_deg, -cfg.steer_deg, 0.0):
            say(f"steer {target:+.0f} deg")
            state["steer"] = target
            _hold(cfg.hold_s, SERIAL_PERIOD_S, send, poll)
            if fb is not None:
                samples_can.append((target, fb.get(SBWS_RW_FEEDBACK_ID, "SteerShaftAngle")))
            fresh = info.get("t", -1e9) > time.monotonic() - 1.0
            samples_info.append((target, info.get("steer_deg") if fresh else None))
        mcs_ok = dec.stats.by_kind.get("info", 0) > 0
        results.append(SubsystemResult("mcs-serial", "pass" if mcs_ok else "fail",
                                       f"{dec.stats.frames} reports ({dec.stats.by_kind}), {dec.stats.corrupt} corrupt"
                                       if mcs_ok else "no info lines from the MCS: check the port, baud and mode"))
        if fb is not None:
            results.append(_steer_check("steering", samples_can, cfg.tol_deg))
        else:
            results.append(_steer_check("steering (MCS info)", samples_info, cfg.tol_deg + 1.0))
        if cfg.throttle:
            say(f"speed {cfg.speed_mps:g} m/s (driven wheels must be off the ground)")
            state["speed"] = cfg.speed_mps
            _hold(max(2.0, cfg.hold_s), SERIAL_PERIOD_S, send, poll)
            v = fb.get(TBWS_FEEDBACK_ID, "Speed") if fb is not None else info.get("speed_mps")
            state["speed"] = 0.0
            ok = v is not None and v >= 0.3 * cfg.speed_mps
            results.append(SubsystemResult("throttle", "pass" if ok else "fail",
                                           f"asked {cfg.speed_mps:g} m/s, measured {v if v is not None else 'none'} m/s"))
        else:
            results.append(SubsystemResult("throttle", "skipped", "not asked (--throttle, wheels off the ground)"))
        results.append(SubsystemResult(
            "brake", "skipped", "cannot be tested over serial: the MCS brakes only when the kart is 1.5 m/s faster "
            "than asked, never on a stand; use --direct on a bench without the MCS"))
        if fb is not None:
            results.append(_feedback_check(fb, dbc, (MCS_COMMAND_ID, TBWS_FEEDBACK_ID, EBS_FEEDBACK_ID,
                                                     SBWS_RW_FEEDBACK_ID, SBWS_HW_FEEDBACK_ID)))
    finally:
        state["steer"], state["speed"] = 0.0, 0.0  # neutral: steer 0, speed 0 (no brake at standstill)
        with contextlib.suppress(WorkFailed):  # the link is gone: nothing more can be sent
            _hold(NEUTRAL_S, SERIAL_PERIOD_S, send)
    return results


def other_sender(bus_fb: Feedback, listen_s: float) -> bool:
    """True if someone else sends 0x100 during ``listen_s``."""
    before = bus_fb.count(MCS_COMMAND_ID)
    time.sleep(listen_s)
    return bus_fb.count(MCS_COMMAND_ID) > before


def run_direct(bus: Any, fb: Feedback, dbc: BusSpec, cfg: SelftestConfig,
               say: Callable[[str], None]) -> list[SubsystemResult]:
    """The direct path: the laptop is the only 0x100 sender (checked first by the caller with other_sender)."""
    import can

    cmd = {"SteerCmd": 0.0, "BrakeCmd": 0.0, "ThrottleCmd": 0.0, "Direction": 1}

    def send() -> None:
        data = dbc.encode(MCS_COMMAND_ID, cmd)
        try:
            bus.send(can.Message(arbitration_id=MCS_COMMAND_ID, is_extended_id=False, data=data))
        except can.CanError as exc:
            raise WorkFailed(f"cannot send 0x100: {exc}") from None

    others = fb.count(MCS_COMMAND_ID)  # our own frames are not received back

    def watch() -> None:
        if fb.count(MCS_COMMAND_ID) > others:
            raise WorkFailed("another node started sending 0x100 during the test (the MCS?); stopped")

    results: list[SubsystemResult] = []
    try:
        samples: list[tuple[float, float | None]] = []
        hw: list[tuple[float, float | None]] = []
        for target in (0.0, cfg.steer_deg, -cfg.steer_deg, 0.0):
            say(f"steer {target:+.0f} deg")
            cmd["SteerCmd"] = round(target)
            _hold(cfg.hold_s, DIRECT_PERIOD_S, send, watch)
            samples.append((target, fb.get(SBWS_RW_FEEDBACK_ID, "SteerShaftAngle")))
            hw.append((target, fb.get(SBWS_HW_FEEDBACK_ID, "HandWheelAngle")))
        results.append(_steer_check("steering", samples, cfg.tol_deg))
        results.append(_steer_check("hand wheel", hw, cfg.tol_deg))
        say(f"brake {cfg.brake_psi:g} psi")
        p0 = fb.get(EBS_FEEDBACK_ID, "BrakePressure")
        cmd["BrakeCmd"] = round(cfg.brake_psi)
        _hold(cfg.hold_s, DIRECT_PERIOD_S, send, watch)
        p1 = fb.get(EBS_FEEDBACK_ID, "BrakePressure")
        ok = p0 is not None and p1 is not None and p1 >= p0 + 0.5 * cfg.brake_psi
        results.append(SubsystemResult("brake", "pass" if ok else "fail",
                                       f"pressure {p0 if p0 is not None else 'none'} -> {p1 if p1 is not None else 'none'}"
                                       f" psi for a {cfg.brake_psi:g} psi command"))
        cmd["BrakeCmd"] = 0.0
        if cfg.throttle:
            say(f"throttle {cfg.throttle_pct:g} % (driven wheels must be off the ground)")
            cmd["ThrottleCmd"] = round(cfg.throttle_pct)
            _hold(max(2.0, cfg.hold_s), DIRECT_PERIOD_S, send, watch)
            v = fb.get(TBWS_FEEDBACK_ID, "Speed")
            cmd["ThrottleCmd"] = 0.0
            ok = v is not None and v > 0.05
            results.append(SubsystemResult("throttle", "pass" if ok else "fail",
                                           f"throttle {cfg.throttle_pct:g} %, measured {v if v is not None else 'none'} m/s"))
        else:
            results.append(SubsystemResult("throttle", "skipped", "throttle 0 (--throttle to test it)"))
        results.append(_feedback_check(fb, dbc, (TBWS_FEEDBACK_ID, EBS_FEEDBACK_ID, SBWS_RW_FEEDBACK_ID,
                                                 SBWS_HW_FEEDBACK_ID)))
    finally:
        # neutral: steer 0, throttle 0, brake applied (the subsystems keep the last 0x100)
        cmd.update({"SteerCmd": 0.0, "ThrottleCmd": 0.0, "BrakeCmd": round(cfg.brake_psi), "Direction": 1})
        with contextlib.suppress(WorkFailed):  # the link is gone: nothing more can be sent
            _hold(NEUTRAL_S, DIRECT_PERIOD_S, send)
    return results
