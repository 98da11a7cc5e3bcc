"""The checks of each device, from what its observer heard (:mod:`av4ev_cli.preflight.observers`).

A device not given is a SKIP, or a FAIL when the mode requires it; a link that failed while
listening adds a "... link: port lost" row first. The verdicts themselves are the pure functions of
:mod:`av4ev_cli.preflight.checks`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from av4ev_cli.preflight import checks as C
from av4ev_cli.preflight.checks import Check
from av4ev_cli.preflight.observers import CanObserver, GnssObserver, ImuObserver, McsObserver


def mcs_checks(m: McsObserver | None, duration_s: float, required: bool) -> list[Check]:
    from av4ev_cli.links.mcs_protocol import REPORT_LEN

    if m is None:
        return [C.skip("MCS link", "no --mcs-port", required, "give --mcs-port (the USB-TTL adapter to the MCS)")]
    out = [C.mcs_info_rate(len(m.info_speeds), duration_s), C.mcs_corrupt(m.bytes_in, m.good_frames, REPORT_LEN),
           C.mcs_standing(m.info_speeds), C.mcs_neutral_echo(m.echoes)]
    if m.error:
        out.insert(0, Check("MCS link", "FAIL", "port lost", "", f"the serial port failed: {m.error}"))
    return out


def can_checks(c: CanObserver | None) -> list[Check]:
    from av4ev_cli.links.can_stats import health_check

    if c is None:
        return [C.skip("CAN", "no --interface")]
    snap = c.snapshot
    assert snap is not None  # taken when the window closed
    res = health_check(snap, c.dbc)
    n = sum(len(v) for v in c.dbc.senders().values())
    out = [C.can_senders(res.issues, n), C.can_error_frames(dict(snap.error_frames), c.interface != "slcan"),
           C.can_bus_load(snap.bus_load_pct)]
    if c.error:
        out.insert(0, Check("CAN interface", "FAIL", "failing", "", c.error))
    return out


def gnss_checks(g: GnssObserver | None, cfg: Any, required: bool, min_fix: Any, imu: bool) -> list[Check]:
    """``cfg``: the PreflightConfig (the duration, the track and its geofence margin)."""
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
    out += _position_checks(fixes[-1] if fixes else None, cfg, required)
    dual_hz = o.headings / cfg.duration_s if o.headings else None
    out.append(C.gnss_heading(dual_hz, imu, required))
    out.append(C.laptop_clock(float(np.median(o.clock_offsets_s)) if o.clock_offsets_s else None))
    if g.error:
        out.insert(0, Check("GNSS link", "FAIL" if required else "WARN", "port lost", "", f"the receiver's port "
                            f"failed: {g.error}"))
    return out


def _position_checks(last: Any, cfg: Any, required: bool) -> list[Check]:
    """The last fix on the track (inside its edges with the margin) and near its start line."""
    track = cfg.track
    if track is not None and track.origin is None:
        return [Check("GNSS on track", "FAIL" if required else "WARN", "track has no origin", "an origin",
                      "the track file needs an origin (lat/lon) for GNSS; import it again with its origin")]
    outside = start = None
    if last is not None and track is not None:
        from av4ev_cli.drive.geofence import TrackFrame
        from av4ev_cli.geo import geodetic_to_local

        x, y, _ = geodetic_to_local(last.lat_deg, last.lon_deg, 0.0, track.origin, track.projection)
        p = np.array([[float(x), float(y)]])
        outside = float(TrackFrame(track).outside_m(p)[0])
        start = float(np.hypot(*(p[0] - track.xy_m[0])))
    return [C.gnss_on_track(outside, cfg.geofence_margin_m, required), C.gnss_start_line(start)]


def imu_checks(i: ImuObserver | None) -> list[Check]:
    if i is None:
        return [C.skip("IMU", "no --imu-port")]
    out = [C.imu_calibration(i.calibration), C.imu_yaw_rate(i.rates)]
    if not i.mode_ok:
        out.append(Check("IMU mode", "WARN", "not set", "IMU mode accepted",
                         "the BNO055 refused the IMU mode: power-cycle it"))
    if i.error:
        out.insert(0, Check("IMU link", "FAIL", "port lost", "", f"the IMU's port failed: {i.error}"))
    return out
