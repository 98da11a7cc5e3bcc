"""The driving loop, one tick: samples -> localisation / perception -> controller -> safety -> command -> log.

:func:`run` knows no backend in particular: it calls ``backend.advance(t)`` for the samples up to
the tick, ``backend.send(steer_deg, speed_mps)`` for the command, and (simulator only)
``backend.truth()`` for the ground-truth metrics. Pursuit ticks at ``pursuit.rate_hz`` (50 Hz),
reactive at the camera rate (30 Hz). Stops are speed 0 with the steering held; on any exit the
stop goes out ``safety.stop_repeats`` times.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from av4ev_cli.drive.backend import Backend
from av4ev_cli.drive.drive_config import DriveConfig
from av4ev_cli.drive.ekf import Ekf
from av4ev_cli.drive.ftg import follow_the_gap
from av4ev_cli.drive.geofence import OffTrackCounter, TrackFrame, footprint
from av4ev_cli.drive.laps import LapCounter
from av4ev_cli.drive.pursuit import Pursuit
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.drive.samples import CameraFrame, GnssFix, ImuSample, McsFeedback
from av4ev_cli.drive.watchdog import Command, Watchdog, cap_speed, stop_command
from av4ev_cli.polyline import EdgeDistance
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle

MODES = ("pursuit", "reactive")


@dataclass
class DriveSetup:
    """Everything a run needs besides the backend."""

    mode: str
    track: Track
    raceline: RaceLine
    vehicle: Vehicle
    cfg: DriveConfig
    laps: int = 3
    duration_s: float | None = None
    max_speed_mps: float = 5.0
    perception: Any = None  # av4ev_cli.perception.pipeline.Perception (reactive)
    realtime: bool = False
    log_raw: bool = False


@dataclass
class Trace:
    """Per-tick record for the plot and the metrics (truth when the backend has it)."""

    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    speed_mps: list[float] = field(default_factory=list)
    xte_m: list[float] = field(default_factory=list)


@dataclass
class RunResult:
    summary: dict[str, Any]
    trace: Trace
    laps: LapCounter


def run(setup: DriveSetup, backend: Backend, log: Any = None, geo: Callable[[float, float], tuple] | None = None,
        should_stop: Callable[[], bool] | None = None,
        status: Callable[[dict[str, Any]], None] | None = None) -> RunResult:
    """Drive until ``laps`` laps, ``duration_s``, a latched stop at standstill, or an exception.

    ``status`` (the live view) gets a small dict of the loop's state every 10 ticks.
    """
    cfg, veh, mode = setup.cfg, setup.vehicle, setup.mode
    reactive = mode == "reactive"
    rate = cfg.camera.rate_hz if reactive else cfg.pursuit.rate_hz
    period_us = round(1e6 / rate)
    max_shaft = math.radians(veh.max_steer_shaft_deg)
    ekf = Ekf(cfg.ekf)
    pursuit = Pursuit(setup.raceline, cfg.pursuit, max_shaft, setup.max_speed_mps)
    needs = ("camera", "mcs") if reactive else ("gnss", "mcs", *backend.needs)
    dog = Watchdog(cfg.safety, needs)
    frame = TrackFrame(setup.track)
    laps = LapCounter(frame)
    off = OffTrackCounter(frame)
    xte = EdgeDistance(setup.raceline.xy_m, setup.raceline.closed)  # cross-track error: distance to the line
    lever = (veh.gnss.antenna_x_m, veh.gnss.antenna_y_m)
    trace = Trace()
    stops: list[dict[str, Any]] = []
    latencies: list[float] = []
    last = Command(0.0, 0.0)
    was_stopped = False
    no_gap = False
    last_frame_t = -math.inf
    gnss_ok_t = -math.inf
    sent_steer = 0.0
    # a replay ends with its log; otherwise --duration, or a generous bound on the laps asked for
    end_s = backend.end_s
    if end_s is not None:
        t_limit = float(end_s) if setup.duration_s is None else min(float(end_s), setup.duration_s)
    elif setup.duration_s is not None:
        t_limit = setup.duration_s
    else:
        t_limit = setup.laps * 2.0 * setup.raceline.lap_time_s(setup.max_speed_mps) + 60.0
    standstill_since: float | None = None
    raw = setup.log_raw and log is not None
    has_truth = backend.has_ground_truth
    wall0 = time.perf_counter()
    k = 0
    t = 0.0
    ended = "laps"
    if log is not None:
        left, right = setup.track.edges()
        log.scene_static(0.0, {"left": (left, (0.9, 0.9, 0.9)), "right": (right, (0.9, 0.9, 0.9)),
                               "raceline": (setup.raceline.xy_m, (0.1, 0.6, 1.0))})
    try:
        while True:
            t = k * period_us / 1e6
            if setup.realtime:
                lag = wall0 + t - time.perf_counter()
                if lag > 0:
                    time.sleep(lag)
            samples = backend.advance(t)
            c0 = time.perf_counter()
            new_frame = None
            for smp in samples:
                if isinstance(smp, ImuSample):
                    ekf.predict_to(smp.t_s)
                    ekf.set_inputs(omega_radps=smp.yaw_rate_radps)
                    if ekf.update_heading(smp.t_s, smp.yaw_rad, cfg.ekf.heading_sigma_rad):
                        dog.seen("heading", smp.t_s)
                    if raw:
                        log.record("/raw/imu", smp.t_s, {"yaw_rad": smp.yaw_rad, "yaw_rate_radps": smp.yaw_rate_radps})
                elif isinstance(smp, McsFeedback):
                    if math.isfinite(smp.speed_mps):
                        ekf.predict_to(smp.t_s)
                        ekf.set_inputs(v_mps=smp.speed_mps)
                        dog.seen("mcs", smp.t_s)
                    if log is not None:
                        log.record("/mcs/feedback", smp.t_s, {"speed_mps": smp.speed_mps, "steer_deg": smp.steer_deg})
                elif isinstance(smp, GnssFix):
                    if raw:
                        log.record("/raw/gnss", smp.t_s, {"x_m": smp.x_m, "y_m": smp.y_m, "sigma_m": smp.sigma_m,
                                                          "quality": smp.quality})
                    if math.isfinite(smp.x_m) and math.isfinite(smp.y_m):
                        sigma = _gnss_sigma(cfg, smp)
                        if ekf.update_position(smp.t_s, smp.x_m, smp.y_m, sigma, lever):
                            dog.seen("gnss", smp.t_s)
                            gnss_ok_t = smp.t_s
                        if log is not None and geo is not None:
                            lat, lon, alt = geo(smp.x_m, smp.y_m)
                            log.gnss(smp.t_s, lat, lon, alt, smp.sigma_m)
                elif isinstance(smp, CameraFrame) and smp.t_s > last_frame_t:
                    new_frame = smp
                    last_frame_t = smp.t_s
                    if raw:
                        log.raw_image(smp.t_s, smp.image, received_s=t)
                    dog.seen("camera", smp.t_s)
            ekf.predict_to(t)
            x, y, yaw = ekf.pose
            truth = backend.truth() if has_truth else None
            tx, ty, tyaw, tv = (truth.x_m, truth.y_m, truth.yaw_rad, truth.speed_mps) if truth is not None else (
                x, y, yaw, ekf.v_mps)
            # one look-up on the track for the footprint, the localised pose and the metrics pose
            pts = np.vstack([footprint(tx, ty, tyaw, veh.length_m, veh.width_m, veh.rear_overhang_m),
                             [[x, y], [tx, ty]]])
            ti, tlat = frame.locate(pts)
            outside = np.maximum(tlat - frame.w_left[ti], -tlat - frame.w_right[ti])
            localised = ekf.initialised and ekf.heading_known and t - gnss_ok_t <= cfg.safety.gnss_max_age_s
            # --- controller
            target = None
            if reactive:
                if new_frame is not None and setup.perception is not None:
                    scan = setup.perception(new_frame.image)  # the ScanResult of this frame
                    g = follow_the_gap(scan.ranges_m, scan.angles_rad, cfg.ftg, veh.steering_ratio, max_shaft)
                    no_gap = not g.found
                    last = Command(math.degrees(g.shaft_rad) if g.found else sent_steer,
                                   min(g.speed_mps, setup.max_speed_mps) if g.found else 0.0)
                    if log is not None:
                        off_xy = setup.perception.cal.reference_offset_m
                        log.scan(new_frame.t_s, scan.angles_rad, scan.ranges_m, off_xy)
                        log.image(new_frame.t_s, new_frame.image)
            elif localised:
                out = pursuit(x, y, yaw, ekf.v_mps, t)
                last = Command(math.degrees(out.shaft_rad), out.speed_mps)
                target = out.target_xy
            else:
                last = Command(sent_steer, 0.0)
            # --- safety
            if localised and outside[4] > cfg.safety.geofence_margin_m:
                dog.latch("geofence", t)
            # the loop's own causes go through the watchdog too, so they get the same resume hold
            own = ("no-gap",) if no_gap else ()
            stopped, causes = dog.update(t, also=own)
            if stopped and causes and not was_stopped:
                backend.disarm()  # the kart: resuming needs the operator to arm again
            if not backend.armed:  # after the disarm, so that the first stop names it
                stopped, causes = dog.update(t, also=(*own, "disarmed"))
            cmd = stop_command(sent_steer) if stopped else last
            cmd = cap_speed(cmd, setup.max_speed_mps)  # the hard cap, last
            backend.send(cmd.steer_deg, cmd.speed_mps)
            sent_steer = cmd.steer_deg
            if stopped and not was_stopped:
                stops.append({"reason": ",".join(causes) if causes else "held", "t_s": round(t, 3)})
                if log is not None:
                    log.record("/drive/watchdog", t, {"event": "stop", "causes": causes})
            elif was_stopped and not stopped and log is not None:
                log.record("/drive/watchdog", t, {"event": "resume"})
            was_stopped = stopped
            c1 = time.perf_counter()
            lat_s = c1 - c0
            latencies.append(lat_s)
            dog.deadline(lat_s > period_us / 1e6)
            # --- metrics and log
            have_pose = truth is not None or localised  # the kart without GNSS has no pose to judge
            e = math.nan
            lap_done = False
            if have_pose:
                off.feed(float(outside[:4].max()))
                # now only where the log or the live view shows it; the trace's all at once at the end
                if (log is not None and truth is not None and k % 5 == 0) or (status is not None and k % 10 == 0):
                    e = xte.one(tx, ty)
                lap_done = laps.update_s(t, float(frame.s[ti[5]]))
            trace.t_s.append(t)
            trace.x_m.append(tx if have_pose else math.nan)
            trace.y_m.append(ty if have_pose else math.nan)
            trace.speed_mps.append(tv)
            trace.xte_m.append(e)
            if log is not None:
                if ekf.initialised:
                    log.pose(t, x, y, yaw)
                log.record("/drive/command", t, {"steer_deg": cmd.steer_deg, "speed_mps": cmd.speed_mps,
                                                 "stopped": stopped})
                if k % 5 == 0:
                    log.record("/drive/timing", t, {"latency_ms": lat_s * 1e3, "period_ms": period_us / 1e3,
                                                    "ages_s": {s: dog.age_s(s, t) for s in needs}})
                    if truth is not None:
                        log.record("/sim/truth", t, {"x_m": tx, "y_m": ty, "yaw_rad": tyaw, "speed_mps": tv,
                                                     "xte_m": e})
                    if target is not None:
                        log.lookahead(t, target[0], target[1])
                log.maybe_flush()
            if status is not None and k % 10 == 0:
                status({"t_s": t, "lap": laps.laps + 1, "laps": setup.laps, "lap_times_s": laps.lap_times_s,
                        "sectors_s": laps.sector_times_s[-1] if laps.sector_times_s else [],
                        "speed_mps": tv, "steer_deg": cmd.steer_deg, "cmd_speed_mps": cmd.speed_mps,
                        "ages_s": {s_: dog.age_s(s_, t) for s_ in needs}, "latency_ms": lat_s * 1e3,
                        "stopped": stopped, "causes": causes, "xte_m": e, "off_track": off.events})
            # --- end of run
            if lap_done and setup.duration_s is None and laps.laps >= setup.laps:
                ended = "laps"
                break
            if t >= t_limit:
                ended = "end-of-log" if end_s is not None and t >= end_s else (
                    "duration" if setup.duration_s is not None else "time-limit")
                break
            if "geofence" in dog.latched and abs(tv) < 0.05:
                standstill_since = t if standstill_since is None else standstill_since
                if t - standstill_since > 2.0:
                    ended = "geofence"
                    break
            if should_stop is not None and should_stop():
                ended = "interrupted"
                stops.append({"reason": "operator", "t_s": round(t, 3)})
                break
            k += 1
    finally:
        for _ in range(cfg.safety.stop_repeats):
            backend.stop(sent_steer)
        if log is not None:
            with contextlib.suppress(Exception):  # never mask the reason the loop is ending
                log.record("/drive/watchdog", t, {"event": "exit", "stops_sent": cfg.safety.stop_repeats,
                                                  "steer_deg": sent_steer})
    x_arr = _fill_cross_track(trace, xte)
    wall = time.perf_counter() - wall0
    x_arr = x_arr[np.isfinite(x_arr)]
    summary = {
        "mode": mode,
        "backend": backend.name,
        "ended": ended,
        "laps_completed": laps.laps,
        "lap_times_s": [round(v, 3) for v in laps.lap_times_s],
        "sector_times_s": [[round(v, 3) for v in s] for s in laps.sector_times_s],
        "raceline_lap_time_s": round(setup.raceline.lap_time_s(setup.max_speed_mps), 3),
        "off_track_events": off.events,
        "max_outside_m": round(off.max_outside_m, 3),
        "footprint_m": {"length_m": veh.length_m, "width_m": veh.width_m,
                        "rear_overhang_m": veh.rear_overhang_m},
        "max_cross_track_error_m": round(float(x_arr.max()), 4) if len(x_arr) else None,
        "rms_cross_track_error_m": round(float(np.sqrt(np.mean(x_arr**2))), 4) if len(x_arr) else None,
        "stops": stops,
        "sim_time_s": round(t, 3),
        "wall_time_s": round(wall, 3),
        "sim_speed_factor": round(t / wall, 2) if wall > 0 else None,
        "loop_latency_p99_ms": round(float(np.percentile(latencies, 99)) * 1e3, 3) if latencies else None,
        "max_speed_mps": setup.max_speed_mps,
    }
    return RunResult(summary, trace, laps)


def _fill_cross_track(trace: Trace, xte: EdgeDistance) -> np.ndarray:
    """``trace.xte_m`` for every tick with a pose (NaN without), in one vectorised query; returned too."""
    xy = np.column_stack([trace.x_m, trace.y_m]).reshape(-1, 2)
    e = np.full(len(xy), np.nan)
    ok = np.isfinite(xy).all(axis=1)
    if ok.any():
        e[ok] = xte(xy[ok])
    trace.xte_m = e.tolist()
    return e


def _gnss_sigma(cfg: DriveConfig, fix: GnssFix) -> float:
    e = cfg.ekf
    return {"rtk-fixed": e.gnss_sigma_fixed_m, "rtk-float": e.gnss_sigma_float_m}.get(fix.quality,
                                                                                      e.gnss_sigma_other_m)
