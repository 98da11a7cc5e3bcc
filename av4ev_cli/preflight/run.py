"""Run the preflight: open every device given, listen to all at once for the duration, then grade.

Required per mode: pursuit needs GNSS and the MCS link, reactive the camera and the MCS link; a
required device that was not given is a FAIL, any other one a SKIP. The devices are read through
the device layer with preflight's observers on them (:mod:`av4ev_cli.preflight.listening`), which
never moves the kart; :mod:`.device_checks` grades what they heard, and the files and the laptop
are checked here.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from av4ev_cli.errors import Av4evError, InputError
from av4ev_cli.preflight import checks as C
from av4ev_cli.preflight import device_checks as D
from av4ev_cli.preflight.checks import Check
from av4ev_cli.preflight.listening import NTRIP_SETTLE_S, NTRIP_WAIT_S, Listening

__all__ = ["NTRIP_SETTLE_S", "NTRIP_WAIT_S", "PreflightConfig", "PreflightResult", "run_preflight"]

REQUIRED = {"pursuit": frozenset({"gnss", "mcs"}), "reactive": frozenset({"camera", "mcs"})}
# expected log rate of a drive (bytes/s): twice what a simulated 30 s drive writes (15 and 103 kB/s,
# docs/preflight.md); --log-raw writes far more
LOG_RATE_BPS = {"pursuit": 30e3, "reactive": 200e3}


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

    if cfg.mode not in REQUIRED:
        raise InputError(f"expected pursuit or reactive, got {cfg.mode!r}", "mode")
    if not (cfg.duration_s > 0 and math.isfinite(cfg.duration_s)):
        raise InputError(f"must be > 0 seconds, got {cfg.duration_s}", "duration_s")
    need = REQUIRED[cfg.mode]
    heard = Listening.open(cfg)
    try:
        heard.listen(cfg.duration_s, cfg.corrections)
    finally:
        heard.close()
    out = D.mcs_checks(heard.mcs, cfg.duration_s, "mcs" in need)
    out.append(C.kill_switch(cfg.kill_switch_tested))
    out += D.can_checks(heard.can)
    out += D.gnss_checks(heard.gnss, cfg, "gnss" in need, cfg.min_fix or FixQuality.RTK_FIXED,
                         imu=heard.imu is not None)
    out += C.ntrip_corrections(None if cfg.corrections is None else cfg.corrections.report(), "gnss" in need)
    out += D.imu_checks(heard.imu)
    if heard.camera is not None or "camera" in need:
        from av4ev_cli.preflight.camera_checks import camera_checks

        out += camera_checks(heard.camera, cfg.duration_s, "camera" in need, cfg.calibration)
    out += files_checks(cfg)
    out += laptop_checks(cfg.log_dir, LOG_RATE_BPS[cfg.mode])
    return PreflightResult(out, cfg.mode, cfg.duration_s)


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
    """The race line fits this track (:func:`av4ev_cli.drive.line_fit.race_line_fit`, the check ``drive`` refuses
    a line by): closed like it, at least half the kart inside each edge (the optimiser's margin is a warning), its
    first point near the start line, the track's way round."""
    from av4ev_cli.drive.line_fit import race_line_fit
    from av4ev_cli.raceline import DEFAULT_MARGIN_M

    half = vehicle.width_m / 2 if vehicle is not None else 0.0
    if line is None:
        return Check("race line", "SKIP", "none given", f"closed, ≥ {half:.2f} + {DEFAULT_MARGIN_M:g} m inside the edges")
    fit = race_line_fit(track, line.xy_m, line.closed, half)
    return Check("race line", fit.status, fit.detail, fit.limit, fit.hint)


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
