"""Headless simulated drives, as a campaign runs them, against the plainest simulator a team would write first.

Run: PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_headless.py [--laps 3] [--repeat 3] [--before DIR]

Prints simulated seconds per wall second (one core) of:
- ``plain``: a kinematic bicycle following purdue-gp's race line by pure pursuit at 50 Hz, plain Python (lists and
  ``math``, a full scan for the nearest point each tick), no EKF, noise, sensors, safety or log: :func:`plain_sim`;
- ``pursuit``: ``av4ev campaign``'s headless run (:func:`av4ev_cli.campaign.runs.run_one`: the track and config
  loaded, the race line, the simulated sensors, EKF, pure pursuit, safety, laps and scores), whole and loop only;
- ``reactive``: the same with the rendered camera, BEV and follow-the-gap.
Issue 21's targets: headless pursuit at least 1/4 of ``plain``; reactive at least twice the speed before the
change. ``--before DIR`` (a checkout of the code before, e.g. ``git worktree add /tmp/before 3dc615d``) runs the
same headless runs on it in a subprocess, interleaved with this checkout's, so both share the machine's state.
Not collected by pytest (pyproject: norecursedirs = tests/benchmarks).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def plain_sim(xs: list[float], ys: list[float], vs: list[float], wheelbase_m: float, max_wheel_rad: float,
              accel_mps2: float, sim_s: float) -> tuple[float, int]:
    """A team's first simulator: (distance driven m, laps) after ``sim_s`` at 50 Hz. Plain Python on purpose."""
    dt, lmin, lmax, vmax = 0.02, 2.0, 5.0, 5.0
    n = len(xs)
    x, y, v = xs[0], ys[0], 0.0
    yaw = math.atan2(ys[1] - ys[0], xs[1] - xs[0])
    driven, laps, last = 0.0, 0, 0
    for _ in range(round(sim_s / dt)):
        near = min(range(n), key=lambda k: (xs[k] - x) ** 2 + (ys[k] - y) ** 2)
        if near < last - n // 2:
            laps += 1
        last = near
        look = lmin + min(v / vmax, 1.0) * (lmax - lmin)
        j = near
        while math.hypot(xs[j] - x, ys[j] - y) < look:
            j = (j + 1) % n
        dx, dy = xs[j] - x, ys[j] - y
        lateral = -math.sin(yaw) * dx + math.cos(yaw) * dy
        delta = math.atan(2.0 * wheelbase_m * lateral / (look * look))
        delta = max(-max_wheel_rad, min(max_wheel_rad, delta))
        v += max(-accel_mps2 * dt, min(accel_mps2 * dt, vs[j] - v))
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += v / wheelbase_m * math.tan(delta) * dt
        driven += v * dt
    return driven, laps


def plain(sim_s: float) -> dict[str, float]:
    """The plain simulator on purdue-gp's race line (optimised once, outside the timing)."""
    from av4ev_cli.drive.race_line import race_line_for
    from av4ev_cli.resources import shipped_dir
    from av4ev_cli.track import load_track
    from av4ev_cli.vehicle import load_vehicle

    track = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    veh = load_vehicle(shipped_dir("calibrations") / "av4ev-gokart.yaml")
    line, _ = race_line_for(track, veh, None, veh.max_speed_mps)
    xs, ys, vs = line.xy_m[:, 0].tolist(), line.xy_m[:, 1].tolist(), line.v_mps.tolist()
    t0 = time.perf_counter()
    driven, laps = plain_sim(xs, ys, vs, veh.wheelbase_m, veh.max_wheel_angle_rad, veh.max_accel_mps2, sim_s)
    wall = time.perf_counter() - t0
    return {"sim_s": sim_s, "wall_s": wall, "factor": sim_s / wall, "laps": laps, "driven_m": driven}


def headless(mode: str, laps: int, seed: int) -> dict[str, float]:
    """One campaign run (``run_one``) of ``mode`` on purdue-gp, after a 1 s one in the same process (a campaign's
    worker has imported everything after its first run): its wall time."""
    from av4ev_cli.campaign.runs import Run, make_plan, run_one
    from av4ev_cli.campaign.spec import CampaignSpec

    def plan(**extra: object):  # type: ignore[no-untyped-def]
        spec = CampaignSpec.model_validate({"mode": mode, "tracks": ["purdue-gp"], "seeds": [seed], **extra})
        return make_plan(spec, "bench", Path.cwd(), Path("/nonexistent-av4ev-config"))

    run_one(plan(duration_s=1.0), Run(0, "purdue-gp", seed, "none", 0))
    plan_ = plan(laps=laps)
    t0 = time.perf_counter()
    row = run_one(plan_, Run(0, "purdue-gp", seed, "none", 0))
    wall = time.perf_counter() - t0
    if row["failed"]:
        raise SystemExit(f"{mode} run failed: {row['error']}")
    return {"sim_s": row["sim_time_s"], "wall_s": wall, "factor": row["sim_time_s"] / wall,
            "laps": row["laps_completed"], "off_track": row["off_track_events"],
            "rms_xte_m": row["rms_cross_track_error_m"], "best_lap_s": row["best_lap_s"]}


def in_checkout(checkout: Path | None, what: str, *args: str) -> dict[str, float]:
    """``what`` (plain|pursuit|reactive) measured by this script in a subprocess on ``checkout`` (None: this one)."""
    root = checkout or Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, __file__, "--one", what, *args], cwd=root, env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.splitlines()[-1])


def show(name: str, runs: list[dict[str, float]]) -> float:
    f = statistics.median(r["factor"] for r in runs)
    r = runs[0]
    extra = "" if "off_track" not in r else (f", laps {r['laps']}, off-track {r['off_track']}, "
                                             f"XTE RMS {r['rms_xte_m']} m, best lap {r['best_lap_s']} s")
    print(f"{name:<28} {f:8.1f}x real time (median of {len(runs)}; {r['sim_s']:.1f} s simulated in "
          f"{statistics.median(x['wall_s'] for x in runs):.2f} s{extra})")
    return f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--before", type=Path, help="a checkout of the code before the change")
    ap.add_argument("--one", choices=("plain", "pursuit", "reactive"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        import cv2

        cv2.setNumThreads(1)  # one core per run, as a campaign's workers run them
        sim_s = 82.0 * a.laps
        print(json.dumps(plain(sim_s) if a.one == "plain" else headless(a.one, a.laps, 0)))
        return
    sides = [("", None)] + ([("before ", a.before)] if a.before else [])
    got: dict[str, list[dict[str, float]]] = {}
    for _ in range(a.repeat):
        for what in ("plain", "pursuit", "reactive"):
            for label, checkout in sides:
                if what == "plain" and label:
                    continue
                got.setdefault(label + what, []).append(in_checkout(checkout, what, "--laps", str(a.laps)))
    print(f"purdue-gp, {a.laps} laps, seed 0, one process per run; {len(os.sched_getaffinity(0))} cores available")
    f = {name: show(name, runs) for name, runs in got.items()}
    print(f"headless pursuit / plain: {f['pursuit'] / f['plain']:.2f} (target >= 0.25)")
    if a.before:
        print(f"pursuit after / before:  {f['pursuit'] / f['before pursuit']:.2f}")
        print(f"reactive after / before: {f['reactive'] / f['before reactive']:.2f} (target >= 2)")


if __name__ == "__main__":
    main()
