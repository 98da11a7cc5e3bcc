"""Benchmark of ``--method fastest`` (run on its own, not a test).

    python tests/benchmarks/bench_fastest.py [--tracks Monza,Spa] [--repeat 1] [--process-repeat 5]

For the 25 TUM racetrack-database circuits with ``race-car`` and the same
circuits scaled to kart size (coordinates and widths / 3) with ``av4ev-gokart``,
at the default step and margin: the lap of the centre line, ``mincurv``,
``mincurv-iter``, ``shortest`` and ``fastest`` (the default), whether the
default is at or below the best of the others (``ok``), and the solve time of
``fastest`` against ``mincurv-iter`` (target: within 5x). Then the whole
``av4ev optimize-raceline purdue-gp`` process at the default method and step
(target: under 1.5 s), best of ``--process-repeat``. A line per case; a track
the vehicle does not fit prints its error.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from av4ev_cli.errors import InputError  # noqa: E402
from av4ev_cli.raceline import DEFAULT_METHOD, optimize  # noqa: E402
from av4ev_cli.track import Track  # noqa: E402
from av4ev_cli.track_import import import_tum_csv  # noqa: E402
from av4ev_cli.vehicle import load_vehicle  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared" / "data"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")
OTHERS = ("mincurv", "mincurv-iter", "shortest")
SCALE = 3.0


def scaled(track: Track, factor: float) -> Track:
    """The track with every coordinate and width divided by ``factor``."""
    return Track(f"{track.name}/{factor:g}", track.xy_m / factor, track.w_right_m / factor, track.w_left_m / factor,
                 track.closed)


def timed(track: Track, veh, method: str, repeat: int):
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = optimize(track, veh, None, method, 0.3)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, res)
    return best


def process_time(args: list[str], repeat: int) -> float:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "av4ev_cli", *args], check=True, capture_output=True, env=env, cwd=REPO)
        best = min(best, time.perf_counter() - t0)
    return float(best)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", default="", help="comma-separated TUM track names (default: all 25)")
    ap.add_argument("--repeat", type=int, default=1, help="timing runs per case (best kept)")
    ap.add_argument("--process-repeat", type=int, default=5)
    args = ap.parse_args()
    car = load_vehicle(REPO / "calibrations" / "race-car.yaml")
    kart = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    folder = SHARED / "tum-racetrack-database" / "tracks"
    names = args.tracks.split(",") if args.tracks else sorted(p.stem for p in folder.glob("*.csv"))
    print(f"default method: {DEFAULT_METHOD}")
    print(f"{'track':16} {'vehicle':12} {'N':>5} {'centre_s':>9} {'mincurv':>9} {'iter':>9} {'shortest':>9} "
          f"{'fastest':>9} {'gain_%':>7} {'selected':>13} {'t_iter':>7} {'t_fast':>7} {'ratio':>6} ok")
    ratios, fails, gains = [], 0, []
    for name in names:
        base = import_tum_csv(folder / f"{name}.csv")
        for track, veh, label in ((base, car, "race-car"), (scaled(base, SCALE), kart, "kart /3")):
            try:
                runs = {m: timed(track, veh, m, args.repeat) for m in (*OTHERS, "fastest")}
            except InputError as exc:
                print(f"{name:16} {label:12} error: {exc}")
                continue
            fast = runs["fastest"][1]
            laps = {m: r[1].line.lap_time_s for m, r in runs.items()}
            best_other = min(fast.centerline.lap_time_s, *(laps[m] for m in OTHERS))
            ok = laps["fastest"] <= best_other + 1e-9
            fails += not ok
            ratio = runs["fastest"][0] / runs["mincurv-iter"][0]
            ratios.append(ratio)
            gain = 100 * (1 - laps["fastest"] / laps["mincurv-iter"])
            gains.append(gain)
            print(f"{name:16} {label:12} {len(fast.alpha_m):5d} {fast.centerline.lap_time_s:9.3f} "
                  f"{laps['mincurv']:9.3f} {laps['mincurv-iter']:9.3f} {laps['shortest']:9.3f} "
                  f"{laps['fastest']:9.3f} {gain:7.3f} {fast.search.selected:>13} {runs['mincurv-iter'][0]:7.3f} "
                  f"{runs['fastest'][0]:7.3f} {ratio:6.2f} {'yes' if ok else 'NO'}", flush=True)
    if ratios:
        print(f"cases {len(ratios)}, default above the best other: {fails}; time fastest/mincurv-iter: median "
              f"{np.median(ratios):.2f}x, max {max(ratios):.2f}x; lap gain over mincurv-iter: median "
              f"{np.median(gains):.3f} %, max {max(gains):.3f} %")
    default = process_time(["optimize-raceline", "purdue-gp", "--json"], args.process_repeat)
    it = process_time(["optimize-raceline", "purdue-gp", "--method", "mincurv-iter", "--json"], args.process_repeat)
    print(f"whole process, purdue-gp, default step: {DEFAULT_METHOD} {default:.3f} s, mincurv-iter {it:.3f} s "
          f"(best of {args.process_repeat})")


if __name__ == "__main__":
    main()
