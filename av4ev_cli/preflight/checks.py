"""The go/no-go checks: each a small function from what was observed to one :class:`Check`.

The functions are pure (observations in, a verdict out), so their limits are tested without a
kart; the observers of :mod:`av4ev_cli.preflight.observers` gather the observations from the device
layer's links, :mod:`.device_checks` and :mod:`.run` wire both.
Statuses: PASS, WARN (the run can go; look at it), FAIL (do not drive), SKIP (not checked: the
device was not given, or it does not report that value).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

Status = Literal["PASS", "WARN", "FAIL", "SKIP"]
ORDER: dict[str, int] = {"PASS": 0, "SKIP": 1, "WARN": 2, "FAIL": 3}

# limits (the docs, docs/preflight.md, explain each)
MCS_INFO_HZ = 20.0
RATE_TOLERANCE = 0.30
CORRUPT_WARN, CORRUPT_FAIL = 0.20, 0.50  # the original code notes ~1 in 5 frames corrupted on the kart
STANDING_MPS = 0.1
NEUTRAL_STEER_RAD, NEUTRAL_SPEED_MPS = 0.01, 0.01
DIFF_AGE_WARN_S, DIFF_AGE_FAIL_S = 3.0, 10.0
SATS_WARN, SATS_FAIL = 10, 6
HDOP_WARN, HDOP_FAIL = 1.5, 3.0
GNSS_HZ = 10.0
GNSS_MAX_GAP_S = 0.5  # the drive's GNSS watchdog
START_LINE_WARN_M = 25.0
CLOCK_WARN_S = 1.0
YAW_RATE_WARN, YAW_RATE_FAIL = 0.02, 0.05  # rad/s, standing
BUS_LOAD_WARN, BUS_LOAD_FAIL = 50.0, 80.0  # %
DISK_WARN_MIN, DISK_FAIL_MIN = 60.0, 15.0
BATTERY_WARN, BATTERY_FAIL = 30.0, 10.0  # %, discharging


@dataclass(frozen=True)
class Check:
    """One row of the verdict; ``hint`` says what to do when it is not PASS."""

    name: str
    status: Status
    value: str = ""
    limit: str = ""
    hint: str = ""

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def skip(name: str, why: str, required: bool = False, hint: str = "") -> Check:
    """Not checked; a FAIL instead when the mode needs it."""
    if required:
        return Check(name, "FAIL", why, "required in this mode", hint or f"give the device ({why})")
    return Check(name, "SKIP", why)


def _grade(value: float, warn: float, fail: float, higher_is_worse: bool = True) -> Status:
    if not math.isfinite(value):
        return "FAIL"
    if higher_is_worse:
        return "FAIL" if value > fail else "WARN" if value > warn else "PASS"
    return "FAIL" if value < fail else "WARN" if value < warn else "PASS"


def _graded(name: str, value: float, warn: float, fail: float, text: str, limit: str, hint: str,
            higher_is_worse: bool = True) -> Check:
    """``value`` against its WARN and FAIL limits; the hint only when it is not a PASS."""
    st = _grade(value, warn, fail, higher_is_worse)
    return Check(name, st, text, limit, "" if st == "PASS" else hint)


# --- MCS serial link -------------------------------------------------------------------------
def mcs_info_rate(n_info: int, duration_s: float) -> Check:
    rate = n_info / duration_s if duration_s > 0 else 0.0
    lim = f"{MCS_INFO_HZ:g} Hz ±{RATE_TOLERANCE:.0%}"
    if n_info == 0:
        return Check("MCS info", "FAIL", "none", lim, "no info report from the MCS: is it powered, the USB-TTL "
                     "adapter on the right port, 115200 baud, TX/RX crossed?")
    ok = abs(rate - MCS_INFO_HZ) <= RATE_TOLERANCE * MCS_INFO_HZ
    return Check("MCS info", "PASS" if ok else "FAIL", f"{rate:.1f} Hz", lim,
                 "" if ok else "info reports at the wrong rate: a loose cable or a noisy line (see MCS corrupt "
                               "frames), or another program reading the port")


def mcs_corrupt(bytes_in: int, good_frames: int, frame_len: int) -> Check:
    """Fraction of the bytes received that did not end up in a good frame, as frames lost."""
    lim = f"≤ {CORRUPT_WARN:.0%} (fail > {CORRUPT_FAIL:.0%})"
    if bytes_in == 0:
        return Check("MCS corrupt frames", "FAIL", "no bytes", lim, "nothing arrives on the MCS serial port")
    expected = bytes_in / frame_len
    frac = max(0.0, 1.0 - good_frames / expected)
    return _graded("MCS corrupt frames", frac, CORRUPT_WARN, CORRUPT_FAIL, f"{frac:.0%}", lim,
                   "many frames arrive corrupted: check the USB-TTL adapter, its ground and the cable run away from "
                   "the motor wires; try another adapter")


def mcs_standing(speeds_mps: list[float]) -> Check:
    lim = f"|v| ≤ {STANDING_MPS:g} m/s"
    if not speeds_mps:
        return Check("MCS standing", "FAIL", "no info", lim, "no measured speed from the MCS (see MCS info)")
    vmax = max(abs(v) for v in speeds_mps)
    ok = vmax <= STANDING_MPS
    return Check("MCS standing", "PASS" if ok else "FAIL", f"{vmax:.2f} m/s", lim,
                 "" if ok else "the MCS measures the kart moving: it must stand still for preflight "
                               "(wheels on the ground, brake on); a reading at rest means a TBWS fault")


def mcs_neutral_echo(echoes: list[tuple[float, float]]) -> Check:
    """``echoes``: (steer rad, speed m/s) of the ``cmmd`` reports heard after the neutral commands settled."""
    lim = "cmmd echoes steer 0, speed 0"
    if not echoes:
        return Check("MCS neutral echo", "FAIL", "no cmmd", lim, "the MCS does not echo the commands: switch it to "
                     "autonomous mode (the laptop's commands are ignored otherwise)")
    bad = [e for e in echoes if abs(e[0]) > NEUTRAL_STEER_RAD or abs(e[1]) > NEUTRAL_SPEED_MPS]
    if bad:
        s, v = bad[-1]
        return Check("MCS neutral echo", "FAIL", f"steer {s:.2f} rad, speed {v:.2f} m/s", lim,
                     "the MCS echoes another command than neutral: is another program (a drive, a self-test) "
                     "writing to the MCS? Stop it")
    return Check("MCS neutral echo", "PASS", f"{len(echoes)} echoes neutral", lim)


def kill_switch(confirmed: bool) -> Check:
    if confirmed:
        return Check("kill switch", "PASS", "tested today (operator)", "confirmed")
    return Check("kill switch", "FAIL", "not confirmed", "confirmed",
                 "test the remote kill switch today (kart on, press it, the kart must cut), then confirm at the "
                 "prompt or give --kill-switch-tested")


# --- CAN ----------------------------------------------------------------------------------------
def can_senders(problems: list[Any], n_senders: int) -> Check:
    """``problems``: :class:`av4ev_cli.links.can_stats.SenderProblem` per message not heard as expected."""
    from av4ev_cli.links.dbc import MCS_COMMAND_ID

    lim = "every DBC sender at its rate ±30%"
    if not problems:
        return Check("CAN senders", "PASS", f"{n_senders} heard", lim)
    hints = []
    if len(problems) >= n_senders:
        hints.append("nothing heard: check the adapter, the bitrate and the termination (120 Ω at each end)")
    else:
        for p in problems:
            what = ("the MCS is off, crashed or cut off from the bus" if p.frame_id == MCS_COMMAND_ID else
                    "that ECU is off, unplugged or crashed: check its power LED and its CAN stub")
            hints.append(f"{p.text}: {what}")
    return Check("CAN senders", "FAIL", f"{len(problems)} of {n_senders} wrong", lim, "; ".join(hints))


def can_error_frames(by_class: dict[str, int], carries_errors: bool) -> Check:
    lim = "0 (bus_off or error_passive fail)"
    n = sum(by_class.values())
    if n == 0:
        return Check("CAN error frames", "PASS", "0" if carries_errors else "0 (this interface carries none)", lim)
    text = ", ".join(f"{k} {v}" for k, v in sorted(by_class.items()))
    severe = by_class.get("bus_off", 0) or by_class.get("error_passive", 0)
    return Check("CAN error frames", "FAIL" if severe else "WARN", text, lim,
                 "set the adapter's sample point to 60 % (docs/can.md), check the termination and the connectors")


def can_bus_load(load_pct: float) -> Check:
    return _graded("CAN bus load", load_pct, BUS_LOAD_WARN, BUS_LOAD_FAIL, f"{load_pct:.1f} %",
                   f"< {BUS_LOAD_WARN:g} % (fail ≥ {BUS_LOAD_FAIL:g} %)", "the bus is busier than the kart's nodes "
                   "make it: another node or a logger sending; find it with can-monitor")


# --- GNSS -----------------------------------------------------------------------------------------
def gnss_fix(qualities: list[Any], min_quality: Any, required: bool) -> Check:
    """``qualities``: FixQuality of every fix heard; the worst counts."""
    lim = f"≥ {min_quality.label}"
    if not qualities:
        return Check("GNSS fix", "FAIL" if required else "WARN", "no fix", lim,
                     "no fix from the receiver: the antenna needs open sky; wait for it after power-on")
    worst = min(qualities)
    if worst >= min_quality:
        return Check("GNSS fix", "PASS", f"{worst.label} ({len(qualities)} fixes)", lim)
    return Check("GNSS fix", "FAIL" if required else "WARN", f"{worst.label} (worst of {len(qualities)})", lim,
                 "no RTK fixed solution: check that the corrections arrive (NTRIP, the radio), the receiver's "
                 "differential age, and open sky over both antennas; wait for rtk-fixed")


def _worst_reported(name: str, values: list[float] | list[int], worst_of: Any, warn: float, fail: float,
                    text_of: Any, limit: str, hint: str, higher_is_worse: bool = True,
                    not_reported: str = "not reported") -> Check:
    """The worst of the values a receiver reported (``worst_of``: max or min), graded; SKIP when none."""
    if not values:
        return Check(name, "SKIP", not_reported, limit)
    worst = worst_of(values)
    return _graded(name, worst, warn, fail, text_of(worst), limit, hint, higher_is_worse)


def gnss_diff_age(ages_s: list[float]) -> Check:
    return _worst_reported("GNSS diff. age", ages_s, max, DIFF_AGE_WARN_S, DIFF_AGE_FAIL_S, lambda v: f"{v:.1f} s",
                           f"≤ {DIFF_AGE_WARN_S:g} s (fail > {DIFF_AGE_FAIL_S:g} s)",
                           "the corrections are late or stopping: check the NTRIP client or the radio link and the "
                           "caster's mountpoint", not_reported="not reported (GGA field 13)")


def gnss_sats(sats: list[int]) -> Check:
    return _worst_reported("GNSS satellites", sats, min, SATS_WARN, SATS_FAIL, str,
                           f"≥ {SATS_WARN} (fail < {SATS_FAIL})",
                           "few satellites: move away from buildings and trees, check the antenna cable",
                           higher_is_worse=False)


def gnss_hdop(hdops: list[float]) -> Check:
    return _worst_reported("GNSS HDOP", hdops, max, HDOP_WARN, HDOP_FAIL, lambda v: f"{v:.2f}",
                           f"≤ {HDOP_WARN:g} (fail > {HDOP_FAIL:g})",
                           "poor satellite geometry: wait a few minutes or move to open sky")


def gnss_rate(times_s: list[float], duration_s: float, required: bool) -> Check:
    lim = f"{GNSS_HZ:g} Hz ±{RATE_TOLERANCE:.0%}, gaps ≤ {GNSS_MAX_GAP_S:g} s"
    if len(times_s) < 2:
        return Check("GNSS rate", "FAIL" if required else "WARN", f"{len(times_s)} fixes", lim,
                     "no fixes with a position: check the port, its baud rate, that it outputs GGA/RMC, and the GNSS fix")
    rate = (len(times_s) - 1) / max(1e-9, times_s[-1] - times_s[0])
    gap = max(max(b - a for a, b in zip(times_s, times_s[1:], strict=False)), duration_s - times_s[-1], 0.0)
    ok = abs(rate - GNSS_HZ) <= RATE_TOLERANCE * GNSS_HZ and gap <= GNSS_MAX_GAP_S
    st: Status = "PASS" if ok else ("FAIL" if required and gap > GNSS_MAX_GAP_S else "WARN")
    return Check("GNSS rate", st, f"{rate:.1f} Hz, max gap {gap:.2f} s", lim,
                 "" if ok else "set the receiver to 10 Hz output; a gap over 0.5 s stops the drive (watchdog)")


def gnss_on_track(outside_m: float | None, margin_m: float, required: bool) -> Check:
    """``outside_m``: how far the antenna is beyond the nearer edge (<= 0 inside); None: no position."""
    lim = f"inside the edges (+{margin_m:g} m)"
    if outside_m is None:
        return Check("GNSS on track", "SKIP", "no position", lim)
    if outside_m <= 0:
        return Check("GNSS on track", "PASS", "inside", lim)
    st: Status = "WARN" if outside_m <= margin_m else ("FAIL" if required else "WARN")
    hint = ("the kart is outside this track's edges: is --track the right track file (and its origin)? "
            "Push the kart onto the track" if outside_m < 1000 else
            f"the kart is {outside_m / 1000:.1f} km from this track: wrong --track, or a wrong origin in it")
    return Check("GNSS on track", st, f"{outside_m:.1f} m outside", lim, hint)


def gnss_start_line(distance_m: float | None) -> Check:
    lim = f"≤ {START_LINE_WARN_M:g} m"
    if distance_m is None:
        return Check("GNSS start line", "SKIP", "no position", lim)
    ok = distance_m <= START_LINE_WARN_M
    return Check("GNSS start line", "PASS" if ok else "WARN", f"{distance_m:.1f} m", lim,
                 "" if ok else "far from the start line: laps count from the first crossing")


def gnss_heading(dual_hz: float | None, imu: bool, required: bool) -> Check:
    lim = "dual-antenna heading or an IMU"
    if dual_hz:
        return Check("GNSS heading", "PASS", f"dual antenna {dual_hz:.1f} Hz" + (" + IMU" if imu else ""), lim)
    if imu:
        return Check("GNSS heading", "WARN" if required else "PASS", "IMU only", lim,
                     "no dual-antenna heading: the IMU is aligned from the GNSS course, so roll the kart straight "
                     "at ≥ 1.5 m/s (manual mode) before it can drive")
    if not required:
        return Check("GNSS heading", "SKIP", "none", lim)
    return Check("GNSS heading", "FAIL", "none", lim,
                 "pursuit needs a heading: a dual-antenna receiver sending HDT or $PSSN,HRP on --gnss-port, "
                 "or the BNO055 on --imu-port")


def laptop_clock(offset_s: float | None) -> Check:
    lim = f"|laptop − GNSS| ≤ {CLOCK_WARN_S:g} s"
    if offset_s is None:
        return Check("laptop clock", "SKIP", "no GNSS time", lim)
    ok = abs(offset_s) <= CLOCK_WARN_S
    return Check("laptop clock", "PASS" if ok else "WARN", f"{offset_s:+.2f} s", lim,
                 "" if ok else "the laptop's clock is off: logs will not line up with other recordings; "
                               "sync it (timedatectl, chrony) while you have network")


# --- RTK corrections (NTRIP) ---------------------------------------------------------------------------
def ntrip_corrections(report: dict[str, Any] | None, required: bool) -> list[Check]:
    """``report``: :meth:`av4ev_cli.gnss.corrections.Corrections.report` (None: no ``--ntrip``)."""
    if report is None:
        return [Check("NTRIP corrections", "SKIP", "no --ntrip")]
    lim = f"frames arriving, age ≤ {DIFF_AGE_WARN_S:g} s (fail > {DIFF_AGE_FAIL_S:g} s)"
    frames, age = report["frames"], report["correction_age_s"]
    bad: Status = "FAIL" if required else "WARN"
    if frames == 0:
        out = [Check("NTRIP corrections", bad, f"no frames ({report['bytes_received']} bytes)", lim,
                     "no RTCM from the caster: is the mountpoint live (av4ev ntrip sourcetable HOST)? Is the laptop "
                     "online? A VRS mountpoint sends nothing until the receiver has a fix (its GGA)")]
    else:
        st = _grade(age if age is not None else math.inf, DIFF_AGE_WARN_S, DIFF_AGE_FAIL_S)
        if st == "FAIL" and not required:
            st = "WARN"
        types = ", ".join(sorted(report["by_type"])) or "?"
        out = [Check("NTRIP corrections", st, f"{report['bytes_per_s']:.0f} B/s, {frames} frames ({types}), "
                     f"age {age:.1f} s", lim,
                     "" if st == "PASS" else "the corrections stopped: the caster or the laptop's network dropped; "
                                             "av4ev reconnects by itself, watch the age")]
        total = frames + report["bad_crc_frames"]
        if report["bad_crc_frames"] > 0.05 * total:
            out.append(Check("NTRIP bad frames", "WARN", f"{report['bad_crc_frames']} of {total}", "≤ 5 %",
                             "many corrupted corrections: a poor mobile link; try another network or mountpoint"))
    if report["write_errors"]:
        st2: Status = bad if report["write_errors"] >= frames else "WARN"
        out.append(Check("RTCM to receiver", st2, f"{report['write_errors']} of {frames} writes failed",
                         "every frame written", "the corrections do not reach the receiver: check --rtcm-port "
                         "(or the receiver's port) and that its input takes RTCM 3"))
    elif frames:
        out.append(Check("RTCM to receiver", "PASS", f"{report['bytes_forwarded']} bytes written",
                         "every frame written"))
    return out


# --- IMU --------------------------------------------------------------------------------------------
def imu_calibration(calib: tuple[int, int, int, int] | None) -> Check:
    """BNO055 CALIB_STAT (sys, gyr, acc, mag), each 0..3. In IMU mode sys and gyr count."""
    lim = "sys, gyr 3 (acc, mag unused in IMU mode)"
    if calib is None:
        return Check("IMU calibration", "FAIL", "no answer", lim,
                     "the BNO055 does not answer: check its UART wiring (115200 8N1) and power")
    s, g, a, m = calib
    worst = min(s, g)
    st: Status = "PASS" if worst == 3 else ("WARN" if worst > 0 else "FAIL")
    return Check("IMU calibration", st, f"sys {s} gyr {g} acc {a} mag {m}", lim,
                 "" if st == "PASS" else "leave the kart standing still for a few seconds so the gyro calibrates; "
                                         "if it stays 0, power-cycle the BNO055")


def imu_yaw_rate(rates_radps: list[float]) -> Check:
    lim = f"|mean| ≤ {YAW_RATE_WARN:g} rad/s (fail > {YAW_RATE_FAIL:g})"
    if not rates_radps:
        return Check("IMU yaw rate", "FAIL", "no samples", lim, "the BNO055 answers no motion reads")
    mean = sum(rates_radps) / len(rates_radps)
    return _graded("IMU yaw rate", abs(mean), YAW_RATE_WARN, YAW_RATE_FAIL, f"{mean:+.3f} rad/s", lim,
                   "the IMU reads a turn while standing: a gyro bias; keep the kart still, power-cycle the BNO055 "
                   "and let it calibrate")


# --- laptop -------------------------------------------------------------------------------------------
def disk(free_bytes: int, rate_bytes_per_s: float) -> Check:
    minutes = free_bytes / rate_bytes_per_s / 60.0 if rate_bytes_per_s > 0 else math.inf
    return _graded("disk", minutes, DISK_WARN_MIN, DISK_FAIL_MIN, f"{free_bytes / 1e9:.1f} GB, {minutes:.0f} min of log",
                   f"≥ {DISK_WARN_MIN:g} min (fail < {DISK_FAIL_MIN:g})", "free disk space: copy old runs/ off the laptop",
                   higher_is_worse=False)


def battery(capacity_pct: float | None, discharging: bool) -> Check:
    lim = f"≥ {BATTERY_WARN:g} % or charging"
    if capacity_pct is None:
        return Check("battery", "SKIP", "not reported", lim)
    if not discharging:
        return Check("battery", "PASS", f"{capacity_pct:.0f} % (charging or full)", lim)
    return _graded("battery", capacity_pct, BATTERY_WARN, BATTERY_FAIL, f"{capacity_pct:.0f} %", lim,
                   "plug the laptop in: a laptop that dies mid-run leaves the MCS on its last command",
                   higher_is_worse=False)
