"""Targets of ``av4ev drive`` on the simulator, shipped Purdue track, defaults (run on its own, not a test).

    python tests/benchmarks/bench_drive.py [--laps 3] [--only pursuit|reactive|faults]

Prints, per run: laps and lap times against the race line's profile lap time, off-track events,
RMS / max cross-track error, stops, the simulated-seconds-per-wall-second speed factor (one core)
and the loop's p99 latency. Targets: pursuit 3 laps without leaving the track, RMS XTE <= 0.15 m,
laps within 5 % of the profile; reactive 3 laps without leaving the track; a 2 s GNSS dropout
stops within 0.5 s of the data going stale and drives on; a camera freeze stops reactive;
speed >= 20x (pursuit) and >= 5x (reactive). tests/drive/test_drive_targets.py asserts the targets but the
speed (``python -m pytest -m slow``).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402

from av4ev_cli.drive.drive_config import DriveConfig  # noqa: E402
from av4ev_cli.drive.loop import DriveSetup, run  # noqa: E402
from av4ev_cli.drive.race_line import race_line_for  # noqa: E402
from av4ev_cli.log.run_log import RunLog  # noqa: E402
from av4ev_cli.perception.calibration import load_calibration  # noqa: E402
from av4ev_cli.resources import shipped_dir  # noqa: E402
from av4ev_cli.sim.faults import Faults, parse_fault  # noqa: E402
from av4ev_cli.sim.sim_backend import make_sim_backend  # noqa: E402
from av4ev_cli.track import load_track  # noqa: E402
from av4ev_cli.vehicle import load_vehicle  # noqa: E402

cv2.setNumThreads(1)


def drive(mode: str, laps: int, faults: tuple[str, ...] = (), duration: float | None = None, log: bool = True,
          overrides: dict | None = None) -> dict:
    track = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    veh = load_vehicle(shipped_dir("calibrations") / "av4ev-gokart.yaml")
    cal = load_calibration(shipped_dir("calibrations") / "oakd-bev.yaml")
    cfg = DriveConfig().with_overrides(overrides or {})
    cap = veh.max_speed_mps
    line, _ = race_line_for(track, veh, None, cap)
    be, per = make_sim_backend(mode, track, line, veh, cal, cfg, 0, Faults(tuple(parse_fault(f) for f in faults)))
    setup = DriveSetup(mode, track, line, veh, cfg, laps=laps, duration_s=duration, max_speed_mps=cap, perception=per)
    with tempfile.TemporaryDirectory() as tmp:
        rl = RunLog(Path(tmp) / "b.mcap", {"bench": "1"}) if log else None
        try:
            res = run(setup, be, rl)
        finally:
            if rl is not None:
                rl.close()
    return res.summary


def show(name: str, s: dict) -> None:
    prof = s["raceline_lap_time_s"]
    laps = ", ".join(f"{t:.2f} ({100 * (t / prof - 1):+.1f} %)" for t in s["lap_times_s"]) or "-"
    print(f"{name}: laps {s['laps_completed']} [{laps}] vs profile {prof:.2f} s; off-track {s['off_track_events']}; "
          f"XTE RMS {s['rms_cross_track_error_m']} m max {s['max_cross_track_error_m']} m; "
          f"stops {s['stops']}; speed {s['sim_speed_factor']}x; p99 {s['loop_latency_p99_ms']} ms")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--laps", type=int, default=3)
    ap.add_argument("--only", choices=("pursuit", "reactive", "faults"))
    a = ap.parse_args()
    if a.only in (None, "pursuit"):
        show("pursuit (defaults: kd 0.02 s, the paper's 1.0 per 50 Hz tick)", drive("pursuit", a.laps))
        show("pursuit (kd 1.0 s, the paper's gain read per second)", drive("pursuit", a.laps, overrides={"pursuit.kd": 1.0}))
    if a.only in (None, "reactive"):
        show("reactive", drive("reactive", a.laps))
    if a.only in (None, "faults"):
        s = drive("pursuit", 1, ("gnss-dropout@30:2",), duration=45.0)
        show("pursuit, gnss-dropout@30:2 (stale from 30.4 s)", s)
        s = drive("reactive", 1, ("camera-freeze@10:1",), duration=15.0)
        show("reactive, camera-freeze@10:1 (stale from ~10.3 s)", s)


if __name__ == "__main__":
    main()
