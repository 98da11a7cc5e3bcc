"""Run the preflight: open every device given, listen to all at once for the duration, then grade.

Required per mode: pursuit needs GNSS and the MCS link, reactive the camera and the MCS link; a
required device that was not given is a FAIL, any other one a SKIP. Nothing here moves the kart
(see :mod:`av4ev_cli.preflight.listen`).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.errors import Av4evError, InputError
from av4ev_cli.preflight import checks as C
from av4ev_cli.preflight.checks import Check

REQUIRED = {"pursuit": frozenset({"gnss", "mcs"}), "reactive": frozenset({"camera", "mcs"})}
# expected log rate of a drive (bytes/s): twice what a simulated 30 s drive writes (15 and 103 kB/s,
# docs/preflight.md); --log-raw writes far more
LOG_RATE_BPS = {"pursuit": 30e3, "reactive": 200e3}
NTRIP_WAIT_S = 10.0  # with --ntrip: how long the first correction may take before the window starts
NTRIP_SETTLE_S = 1.0  # then this long for the receiver to use it (an RTK fix comes within ~1 s)


@dataclass
class PreflightConfig:
    """What to check. Device fields None: not given. ``files``: name -> loader (raises on a bad file)."""

    mode: str = "pursuit"
    duration_s: float = 5.0
    mcs_port: str | None = None
    gnss_port: str | None = None
    gnss_baud: int = 115200
    gpsd: str | None = None
    imu_port: str | None = None
    camera: str | None = None
    can_interface: str | None = None
    can_channel: str | None = None
    can_bitrate: int = 50000
    can_sample_point: float | None = None
    kill_switch_tested: bool = False
    min_fix: Any = None  # FixQuality; default rtk-fixed
    track: Any = None  # a loaded Track (for the GNSS position checks and the race line)
    raceline: Any = None  # a RaceLine, or None
    vehicle: Any = None
    calibration: Any = None  # a BevCalibration (the camera's perceive check)
    geofence_margin_m: float = 1.0
    files: dict[str, Callable[[], Any]] = field(default_factory=dict)
    log_dir: Path = Path(".")
    corrections: Any = None  # a started gnss.corrections.Corrections (--ntrip), or None


@dataclass
class PreflightResult:
    checks: list[Check]
    mode: str
    duration_s: float

    @property
    def ok(self) -> bool:
        return not any(c.status == "FAIL" for c in self.checks)

    def as_json(self) -> dict[str, Any]:
        return {"ok": self.ok, "mode": self.mode, "duration_s": self.duration_s,
                "failed": [c.name for c in self.checks if c.status == "FAIL"],
                "checks": [c.as_json() for c in self.checks]}


def run_preflight(cfg: PreflightConfig) -> PreflightResult:
    """Open, listen ``duration_s``, close, grade. Opening errors (bad port) are InputErrors."""
    from av4ev_cli.gnss.fix import FixQuality
    from av4ev_cli.preflight.listen import CanListener, GnssListener, ImuListener, McsListener

    if cfg.mode not in REQUIRED:
        raise InputError(f"expected pursuit or reactive, got {cfg.mode!r}", "mode")
    if not (cfg.duration_s > 0 and math.isfinite(cfg.duration_s)):
        raise InputError(f"must be > 0 seconds, got {cfg.duration_s}", "duration_s")
    need = REQUIRED[cfg.mode]
    listeners: dict[str, Any] = {}
    try:
        if cfg.mcs_port is not None:
            listeners["mcs"] = McsListener(cfg.mcs_port)
        if cfg.can_interface is not None:
            from av4ev_cli.links.dbc import load_dbc

            listeners["can"] = CanListener(cfg.can_interface, cfg.can_channel, cfg.can_bitrate, cfg.can_sample_point,
                                           cfg.duration_s, load_dbc())
        if cfg.gnss_port is not None or cfg.gpsd is not None:
            corr = cfg.corrections
            listeners["gnss"] = GnssListener(cfg.gnss_port, cfg.gnss_baud, cfg.gpsd,
                                             on_fix=None if corr is None else corr.on_fix,
                                             attach=None if corr is None else corr.attach_receiver_port)
        if cfg.imu_port is not None:
            listeners["imu"] = ImuListener(cfg.imu_port)
        if cfg.camera is not None:
            from av4ev_cli.preflight.camera_checks import CameraListener

            listeners["camera"] = CameraListener(cfg.camera)
    except BaseException:
        for lst in listeners.values():
            with contextlib.suppress(Exception):
                lst.close()
        raise
    try:
        if cfg.corrections is not None and "gnss" in listeners:
            _wait_for_corrections(listeners["gnss"], cfg.corrections)
        for lst in listeners.values():
            if not lst.started:
                lst.start()
        t_end = time.monotonic() + cfg.duration_s
        while time.monotonic() < t_end:
            time.sleep(min(0.05, max(0.0, t_end - time.monotonic())))
    finally:
        for lst in listeners.values():
            if lst.started:
                lst.finish()
            else:
                with contextlib.suppress(Exception):
                    lst.close()
    out: list[Check] = []
    out += _mcs(listeners.get("mcs"), cfg, "mcs" in need)
    out.append(C.kill_switch(cfg.kill_switch_tested))
    out += _can(listeners.get("can"))
    out += _gnss(listeners.get("gnss"), cfg, "gnss" in need, cfg.min_fix or FixQuality.RTK_FIXED,
                 imu="imu" in listeners)
    out += C.ntrip_corrections(None if cfg.corrections is None else cfg.corrections.report(), "gnss" in need)
    out += _imu(listeners.get("imu"))
    if "camera" in listeners or "camera" in need:
        from av4ev_cli.preflight.camera_checks import camera_checks

        out += camera_checks(listeners.get("camera"), cfg.duration_s, "camera" in need, cfg.calibration)
    out += files_checks(cfg)
    out += laptop_checks(cfg.log_dir, LOG_RATE_BPS[cfg.mode])
    return PreflightResult(out, cfg.mode, cfg.duration_s)


def _wait_for_corrections(gnss: Any, corrections: Any) -> None:
    """The receiver is read (its fixes go to the caster as GGA: a VRS mountpoint waits for them) until
    the first correction is forwarded, then a second for the receiver to use it; what it said before
    does not count."""
    gnss.start()
    if corrections.wait_first_frame(NTRIP_WAIT_S):
        time.sleep(NTRIP_SETTLE_S)
    gnss.restart()


def _mcs(m: Any, cfg: PreflightConfig, required: bool) -> list[Check]:
    from av4ev_cli.links.mcs_serial import REPORT_LEN

    if m is None:
        return [C.skip("MCS link", "no --mcs-port", required, "give --mcs-port (the USB-TTL adapter to the MCS)")]
    out = [C.mcs_info_rate(len(m.info_speeds), cfg.duration_s),
           C.mcs_corrupt(m.bytes_in, m.decoder.stats.frames, REPORT_LEN),
           C.mcs_standing(m.info_speeds), C.mcs_neutral_echo(m.echoes)]
    if m.error:
        out.insert(0, Check("MCS link", "FAIL", "port lost", "", f"the serial port failed: {m.error}"))
    return out


def _can(c: Any) -> list[Check]:
    from av4ev_cli.links.can_stats import health_check

    if c is None:
        return [C.skip("CAN", "no --interface")]
    snap = c.snapshot
    res = health_check(snap, c.dbc)
    n = sum(len(v) for v in c.dbc.senders().values())
    out = [C.can_senders(res.issues, n), C.can_error_frames(dict(snap.error_frames), c.interface != "slcan"),
           C.can_bus_load(snap.bus_load_pct)]
    if c.error:
        out.insert(0, Check("CAN interface", "FAIL", "failing", "", c.error))
    return out


def _gnss(g: Any, cfg: PreflightConfig, required: bool, min_fix: Any, imu: bool) -> list[Check]:
    if g is None:
        out = [C.skip("GNSS", "no --gnss-port or --gpsd", required,
                      "give --gnss-port (the receiver's NMEA port) or --gpsd HOST:PORT")]
        if required:
            out.append(C.gnss_heading(None, imu, required))
        return out
    o = g.obs
    fixes = [f for _, f in o.fixes]
    times = [t for t, _ in o.fixes]
    out = [C.gnss_fix([f.quality for f in fixes], min_fix, required), C.gnss_diff_age(o.diff_ages_s),
           C.gnss_sats([f.sats for f in fixes if f.sats is not None]),
           C.gnss_hdop([f.hdop for f in fixes if f.hdop is not None]),
           C.gnss_rate(times, cfg.duration_s, required)]
    outside = start = None
    if fixes and cfg.track is not None and cfg.track.origin is not None:
        from av4ev_cli.drive.geofence import TrackFrame
        from av4ev_cli.geo import geodetic_to_local

        last = fixes[-1]
        x, y, _ = geodetic_to_local(last.lat_deg, last.lon_deg, 0.0, cfg.track.origin, cfg.track.projection)
        p = np.array([[float(x), float(y)]])
        outside = float(TrackFrame(cfg.track).outside_m(p)[0])
        start = float(np.hypot(*(p[0] - cfg.track.xy_m[0])))
    if cfg.track is not None and cfg.track.origin is None:
        out.append(Check("GNSS on track", "FAIL" if required else "WARN", "track has no origin", "an origin",
                         "the track file needs an origin (lat/lon) for GNSS; import it again with its origin"))
    else:
        out.append(C.gnss_on_track(outside, cfg.geofence_margin_m, required))
        out.append(C.gnss_start_line(start))
    dual_hz = o.headings / cfg.duration_s if o.headings else None
    out.append(C.gnss_heading(dual_hz, imu, required))
    out.append(C.laptop_clock(float(np.median(o.clock_offsets_s)) if o.clock_offsets_s else None))
    if g.error:
        out.insert(0, Check("GNSS link", "FAIL" if required else "WARN", "port lost", "", f"the receiver's port "
                            f"failed: {g.error}"))
    return out


def _imu(i: Any) -> list[Check]:
    if i is None:
        return [C.skip("IMU", "no --imu-port")]
    out = [C.imu_calibration(i.calibration), C.imu_yaw_rate(i.rates)]
    if not i.mode_ok:
        out.append(Check("IMU mode", "WARN", "not set", "IMU mode accepted",
                         "the BNO055 refused the IMU mode: power-cycle it"))
    if i.error:
        out.insert(0, Check("IMU link", "FAIL", "port lost", "", f"the IMU's port failed: {i.error}"))
    return out


def files_checks(cfg: PreflightConfig) -> list[Check]:
    """Each file loads; the race line is closed, inside the edges with the margin, and starts near the line."""
    out = []
    for name, load in cfg.files.items():
        try:
            load()
            out.append(Check(f"{name} file", "PASS", "loads", "valid"))
        except Av4evError as exc:
            out.append(Check(f"{name} file", "FAIL", "does not load", "valid", str(exc)))
        except (OSError, ValueError) as exc:
            out.append(Check(f"{name} file", "FAIL", "does not load", "valid", f"{type(exc).__name__}: {exc}"))
    if cfg.track is not None:
        out.append(raceline_check(cfg.track, cfg.raceline, cfg.vehicle))
    return out


def raceline_check(track: Any, line: Any, vehicle: Any) -> Check:
    """The race line fits this track: closed like it, its points at least half the kart inside each edge
    (the optimiser's margin is a warning), its first point near the start line."""
    from av4ev_cli.drive.geofence import TrackFrame
    from av4ev_cli.raceline import DEFAULT_MARGIN_M

    half = vehicle.width_m / 2 if vehicle is not None else 0.0
    lim = f"closed, ≥ {half:.2f} + {DEFAULT_MARGIN_M:g} m inside the edges"
    if line is None:
        return Check("race line", "SKIP", "none given", lim)
    xy = line.xy_m
    if track.closed:
        seg = np.hypot(*np.diff(xy, axis=0).T)
        gap = float(np.hypot(*(xy[-1] - xy[0])))
        if not line.closed or gap > max(3 * float(np.median(seg)), 1.0):
            return Check("race line", "FAIL", f"open (gap {gap:.1f} m)", lim,
                         "the race line does not close on this closed track: export it again with optimize-raceline")
    clearance = float(-np.max(TrackFrame(track).outside_m(xy))) - half  # body's distance inside the nearer edge
    start = float(np.min(np.hypot(*(xy - track.xy_m[0]).T)))
    if clearance < 0:
        return Check("race line", "FAIL", f"{-clearance:.2f} m outside", lim,
                     "the race line leaves this track: is it for this track (--track)? Optimise it again")
    if start > 10.0:
        return Check("race line", "FAIL", f"{start:.0f} m from the start line", lim,
                     "the race line does not pass the start line: it belongs to another track or origin")
    if clearance < DEFAULT_MARGIN_M - 0.05:
        return Check("race line", "WARN", f"clearance {clearance:.2f} m", lim,
                     "the race line runs closer to an edge than optimize-raceline's margin")
    return Check("race line", "PASS", f"clearance {clearance:.2f} m", lim)


def laptop_checks(log_dir: Path, rate_bps: float) -> list[Check]:
    d = Path(log_dir)
    while not d.exists() and d != d.parent:
        d = d.parent
    out = [C.disk(shutil.disk_usage(d).free, rate_bps)]
    cap, discharging = _battery()
    out.append(C.battery(cap, discharging))
    return out


def _battery(root: Path = Path("/sys/class/power_supply")) -> tuple[float | None, bool]:
    """(capacity %, discharging) of the first battery /sys reports; (None, False) without one."""
    try:
        names = sorted(os.listdir(root))
    except OSError:
        return None, False
    for n in names:
        p = root / n
        try:
            if (p / "type").read_text().strip() != "Battery":
                continue
            cap = float((p / "capacity").read_text().strip())
            status = (p / "status").read_text().strip().lower() if (p / "status").exists() else "unknown"
        except (OSError, ValueError):
            continue
        return cap, status == "discharging"
    return None, False
