"""The actuator self-test with the kart on a stand: serial path (through the MCS) or direct (0x100 from the laptop).

* Serial (default): commands go over the MCS link (:class:`~av4ev_cli.links.mcs_link.McsLink`)
  to the MCS, the way autonomous mode drives the kart: a steering sweep, then (only if asked) a
  short speed command. A CAN adapter, if given, only listens; without one the MCS's ``info``
  reports are the feedback. The brake cannot be tested this way: the MCS brakes only when the
  measured speed is 1.5 m/s above the command, never on a stand.
* Direct (a bench without the MCS): the laptop sends 0x100 itself at 20 Hz over the CAN link
  (:class:`~av4ev_cli.links.can_link.CanLink`), after listening first and refusing if anyone else
  sends 0x100 (two senders of one ID corrupt the bus).

The feedback is heard by listeners on the links (:class:`Feedback` on CAN, :class:`InfoReports`
on the MCS link). Both paths always end in neutral, after an error or Ctrl-C too: over serial
steer 0 and speed 0 (no brake at standstill), directly steer 0, throttle 0 and the brake applied.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.errors import WorkFailed
from av4ev_cli.links import dbc
from av4ev_cli.links.can_link import CanLink
from av4ev_cli.links.mcs_link import McsLink
from av4ev_cli.links.mcs_protocol import Report
from av4ev_cli.links.wire import error_text

SERIAL_PERIOD_S = 0.1  # commands to the MCS at 10 Hz
DIRECT_PERIOD_S = 0.05  # 0x100 at the firmware's 20 Hz
NEUTRAL_S = 0.5
INFO_MAX_AGE_S = 1.0  # an info report older than this is no measurement of the step
SUBSYSTEM_IDS = (dbc.TBWS_FEEDBACK_ID, dbc.EBS_FEEDBACK_ID, dbc.SBWS_RW_FEEDBACK_ID, dbc.SBWS_HW_FEEDBACK_ID)
BRAKE_OVER_SERIAL = ("cannot be tested over serial: the MCS brakes only when the kart is 1.5 m/s faster than asked, "
                     "never on a stand; use --direct on a bench without the MCS")

Say = Callable[[str], None]
Done = Callable[[], None] | None  # called once the neutral commands went out (after an error or a signal too)
Samples = list[tuple[float, float | None]]  # (commanded, measured at the end of the hold) per sweep step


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
    """A CAN link listener keeping the last decoded signals and arrival time (s, the link's clock) of every
    DBC frame."""

    def __init__(self, spec: dbc.BusSpec) -> None:
        self.spec = spec
        self._seen = _Seen()
        self._lock = threading.Lock()

    def __call__(self, t_s: float, msg: Any) -> None:
        if msg.is_error_frame:
            return
        sig = self.spec.decode(msg.arbitration_id, bytes(msg.data))
        if sig is None:
            return
        with self._lock:
            fid = msg.arbitration_id
            self._seen.values[fid] = sig
            self._seen.times[fid] = t_s
            self._seen.counts[fid] = self._seen.counts.get(fid, 0) + 1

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


class InfoReports:
    """An MCS link listener keeping the last ``info`` report: measured steer (deg) and speed (m/s)."""

    def __init__(self) -> None:
        self._last: tuple[float, float, float] | None = None  # (t_s, steer_deg, speed_mps)

    def __call__(self, t_s: float, rep: Report) -> None:
        if rep.kind == "info":
            self._last = (t_s, math.degrees(rep.steer_rad), rep.speed_mps)

    def steer_deg(self, max_age_s: float = INFO_MAX_AGE_S) -> float | None:
        last = self._last
        return last[1] if last is not None and last[0] > time.monotonic() - max_age_s else None

    def speed_mps(self) -> float | None:
        return None if self._last is None else self._last[2]


def _steer_check(name: str, samples: Samples, tol: float) -> SubsystemResult:
    bad = [(c, m) for c, m in samples if m is None or abs(m - c) > tol]
    text = ", ".join(f"{c:+.0f}->{'none' if m is None else f'{m:+.1f}'}" for c, m in samples)
    if bad:
        return SubsystemResult(name, "fail", f"commanded->measured deg: {text} (tolerance ±{tol:g})")
    return SubsystemResult(name, "pass", f"commanded->measured deg: {text}")


def _feedback_check(fb: Feedback, ids: tuple[int, ...]) -> SubsystemResult:
    by_id = fb.spec.by_id
    silent = [f"0x{f:03X} {by_id[f].name}" for f in ids if f in by_id and fb.count(f) == 0]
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


def _sweep(cfg: SelftestConfig, say: Say, steer_to: Callable[[float], None],
           readings: dict[str, Callable[[], float | None]]) -> dict[str, Samples]:
    """The steering sweep 0, +A, -A, 0: ``steer_to`` commands each step and holds it; then every reading."""
    got: dict[str, Samples] = {name: [] for name in readings}
    for target in (0.0, cfg.steer_deg, -cfg.steer_deg, 0.0):
        say(f"steer {target:+.0f} deg")
        steer_to(target)
        for name, read in readings.items():
            got[name].append((target, read()))
    return got


def run_selftest(cfg: SelftestConfig, spec: dbc.BusSpec, say: Say, *, mcs: McsLink | None,
                 can_link: CanLink | None, on_neutral: Done = None) -> list[SubsystemResult]:
    """The self-test: the serial path over ``mcs`` (the CAN link, if given, only listening), or without ``mcs``
    the direct path on ``can_link``, refused when another node sends 0x100. Starts the links it is given.
    ``on_neutral`` is called once the neutral commands went out, also when an error or a signal ends the test."""
    fb = Feedback(spec)
    if can_link is not None:
        can_link.add_listener(fb)
        can_link.start()
    if mcs is not None:
        return run_serial(mcs, fb if can_link is not None else None, cfg, say, on_neutral)
    if can_link is None:
        raise ValueError("the direct self-test needs a CAN link")
    if other_sender(fb, cfg.listen_s):
        raise WorkFailed("another node sends 0x100 (the MCS?): two senders of one ID corrupt the bus. "
                         "Unplug the MCS for --direct, or use the serial path (--port)")
    return run_direct(can_link, fb, cfg, say, on_neutral)


# --- the serial path ----------------------------------------------------------------------------------
class _SerialCommand:
    """The command held on the MCS link, written at 10 Hz; a failing port ends the test (WorkFailed)."""

    def __init__(self, mcs: McsLink) -> None:
        self.mcs, self.steer_deg, self.speed_mps = mcs, 0.0, 0.0

    def send(self) -> None:
        try:
            self.mcs.send(self.steer_deg, self.speed_mps)
        except Exception as exc:  # pyserial's SerialException: the adapter went away
            raise WorkFailed(f"serial port failed: {error_text(exc)}") from None

    def watch(self) -> None:
        failed = self.mcs.stats().last_error
        if failed is not None:
            raise WorkFailed(f"serial port failed: {error_text(failed)}")

    def hold(self, seconds: float) -> None:
        _hold(seconds, SERIAL_PERIOD_S, self.send, self.watch)

    def neutral(self) -> bool:
        """Steer 0, speed 0 (no brake at standstill) for NEUTRAL_S; False if the link is gone."""
        self.steer_deg, self.speed_mps = 0.0, 0.0
        try:
            _hold(NEUTRAL_S, SERIAL_PERIOD_S, self.send)
        except WorkFailed:  # the link is gone: nothing more can be sent
            return False
        return True


def run_serial(mcs: McsLink, fb: Feedback | None, cfg: SelftestConfig, say: Say,
               on_neutral: Done = None) -> list[SubsystemResult]:
    """The serial path: commands over ``mcs`` (started here if it is not), ``fb`` a CAN feedback listening
    on a CAN link (or None: the MCS's info reports are the feedback)."""
    info = InfoReports()
    mcs.add_listener(info)
    if not mcs.started:
        mcs.start()
    cmd = _SerialCommand(mcs)
    results: list[SubsystemResult] = []
    try:
        results += _serial_steering(cmd, info, fb, cfg, say)
        results.append(_serial_throttle(cmd, info, fb, cfg, say))
        results.append(SubsystemResult("brake", "skipped", BRAKE_OVER_SERIAL))
        if fb is not None:
            results.append(_feedback_check(fb, (dbc.MCS_COMMAND_ID, *SUBSYSTEM_IDS)))
    finally:
        if cmd.neutral() and on_neutral is not None:
            on_neutral()
    return results


def _serial_steering(cmd: _SerialCommand, info: InfoReports, fb: Feedback | None, cfg: SelftestConfig,
                     say: Say) -> list[SubsystemResult]:
    def steer_to(target: float) -> None:
        cmd.steer_deg = target
        cmd.hold(cfg.hold_s)

    readings: dict[str, Callable[[], float | None]] = {"info": info.steer_deg}
    if fb is not None:
        readings["can"] = lambda: fb.get(dbc.SBWS_RW_FEEDBACK_ID, "SteerShaftAngle")
    got = _sweep(cfg, say, steer_to, readings)
    st = cmd.mcs.decoder.stats
    heard = st.by_kind.get("info", 0) > 0
    out = [SubsystemResult("mcs-serial", "pass" if heard else "fail",
                           f"{st.frames} reports ({st.by_kind}), {st.corrupt} corrupt" if heard
                           else "no info lines from the MCS: check the port, baud and mode")]
    if fb is not None:
        out.append(_steer_check("steering", got["can"], cfg.tol_deg))
    else:
        out.append(_steer_check("steering (MCS info)", got["info"], cfg.tol_deg + 1.0))
    return out


def _serial_throttle(cmd: _SerialCommand, info: InfoReports, fb: Feedback | None, cfg: SelftestConfig,
                     say: Say) -> SubsystemResult:
    if not cfg.throttle:
        return SubsystemResult("throttle", "skipped", "not asked (--throttle, wheels off the ground)")
    say(f"speed {cfg.speed_mps:g} m/s (driven wheels must be off the ground)")
    cmd.speed_mps = cfg.speed_mps
    cmd.hold(max(2.0, cfg.hold_s))
    v = fb.get(dbc.TBWS_FEEDBACK_ID, "Speed") if fb is not None else info.speed_mps()
    cmd.speed_mps = 0.0
    ok = v is not None and v >= 0.3 * cfg.speed_mps
    return SubsystemResult("throttle", "pass" if ok else "fail",
                           f"asked {cfg.speed_mps:g} m/s, measured {v if v is not None else 'none'} m/s")


# --- the direct path ----------------------------------------------------------------------------------
def other_sender(fb: Feedback, listen_s: float) -> bool:
    """True if someone else sends 0x100 during ``listen_s``."""
    before = fb.count(dbc.MCS_COMMAND_ID)
    time.sleep(listen_s)
    return fb.count(dbc.MCS_COMMAND_ID) > before


class _DirectCommand:
    """0x100 sent from the laptop at 20 Hz; another 0x100 sender heard ends the test (WorkFailed)."""

    def __init__(self, can_link: CanLink, fb: Feedback) -> None:
        self.link, self.fb = can_link, fb
        self.signals: dict[str, float] = {"SteerCmd": 0.0, "BrakeCmd": 0.0, "ThrottleCmd": 0.0, "Direction": 1}
        self._others = fb.count(dbc.MCS_COMMAND_ID)  # our own frames are not received back

    def send(self) -> None:
        import can

        data = self.fb.spec.encode(dbc.MCS_COMMAND_ID, self.signals)
        try:
            self.link.send(can.Message(arbitration_id=dbc.MCS_COMMAND_ID, is_extended_id=False, data=data))
        except (can.CanError, OSError) as exc:  # python-can's text can be long: its first line
            raise WorkFailed(f"cannot send 0x100: {error_text(exc)}") from None

    def watch(self) -> None:
        if self.fb.count(dbc.MCS_COMMAND_ID) > self._others:
            raise WorkFailed("another node started sending 0x100 during the test (the MCS?); stopped")

    def hold(self, seconds: float) -> None:
        _hold(seconds, DIRECT_PERIOD_S, self.send, self.watch)

    def neutral(self, brake_psi: float) -> bool:
        """Steer 0, throttle 0, the brake applied (the subsystems keep the last 0x100); False if the link is gone."""
        self.signals.update({"SteerCmd": 0.0, "ThrottleCmd": 0.0, "BrakeCmd": round(brake_psi), "Direction": 1})
        try:
            _hold(NEUTRAL_S, DIRECT_PERIOD_S, self.send)
        except WorkFailed:  # the link is gone: nothing more can be sent
            return False
        return True


def run_direct(can_link: CanLink, fb: Feedback, cfg: SelftestConfig, say: Say,
               on_neutral: Done = None) -> list[SubsystemResult]:
    """The direct path: the laptop is the only 0x100 sender (checked first by the caller with other_sender);
    ``fb`` listens on ``can_link``."""
    cmd = _DirectCommand(can_link, fb)
    results: list[SubsystemResult] = []
    try:
        results += _direct_steering(cmd, fb, cfg, say)
        results.append(_direct_brake(cmd, fb, cfg, say))
        results.append(_direct_throttle(cmd, fb, cfg, say))
        results.append(_feedback_check(fb, SUBSYSTEM_IDS))
    finally:
        if cmd.neutral(cfg.brake_psi) and on_neutral is not None:
            on_neutral()
    return results


def _direct_steering(cmd: _DirectCommand, fb: Feedback, cfg: SelftestConfig, say: Say) -> list[SubsystemResult]:
    def steer_to(target: float) -> None:
        cmd.signals["SteerCmd"] = round(target)
        cmd.hold(cfg.hold_s)

    got = _sweep(cfg, say, steer_to, {"steering": lambda: fb.get(dbc.SBWS_RW_FEEDBACK_ID, "SteerShaftAngle"),
                                      "hand wheel": lambda: fb.get(dbc.SBWS_HW_FEEDBACK_ID, "HandWheelAngle")})
    return [_steer_check(name, samples, cfg.tol_deg) for name, samples in got.items()]


def _direct_brake(cmd: _DirectCommand, fb: Feedback, cfg: SelftestConfig, say: Say) -> SubsystemResult:
    say(f"brake {cfg.brake_psi:g} psi")
    p0 = fb.get(dbc.EBS_FEEDBACK_ID, "BrakePressure")
    cmd.signals["BrakeCmd"] = round(cfg.brake_psi)
    cmd.hold(cfg.hold_s)
    p1 = fb.get(dbc.EBS_FEEDBACK_ID, "BrakePressure")
    cmd.signals["BrakeCmd"] = 0.0
    ok = p0 is not None and p1 is not None and p1 >= p0 + 0.5 * cfg.brake_psi
    return SubsystemResult("brake", "pass" if ok else "fail",
                           f"pressure {p0 if p0 is not None else 'none'} -> {p1 if p1 is not None else 'none'}"
                           f" psi for a {cfg.brake_psi:g} psi command")


def _direct_throttle(cmd: _DirectCommand, fb: Feedback, cfg: SelftestConfig, say: Say) -> SubsystemResult:
    if not cfg.throttle:
        return SubsystemResult("throttle", "skipped", "throttle 0 (--throttle to test it)")
    say(f"throttle {cfg.throttle_pct:g} % (driven wheels must be off the ground)")
    cmd.signals["ThrottleCmd"] = round(cfg.throttle_pct)
    cmd.hold(max(2.0, cfg.hold_s))
    v = fb.get(dbc.TBWS_FEEDBACK_ID, "Speed")
    cmd.signals["ThrottleCmd"] = 0.0
    ok = v is not None and v > 0.05
    return SubsystemResult("throttle", "pass" if ok else "fail",
                           f"throttle {cfg.throttle_pct:g} %, measured {v if v is not None else 'none'} m/s")
