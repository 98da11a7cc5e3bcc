"""Solve-time benchmark of ``av4ev optimize-raceline`` (run on its own, not a test).

    python tests/benchmarks/bench_raceline.py [--repeat 3]

Prints the whole optimisation time (preprocess + QP + velocity profile) and the
per-stage split for the shipped Purdue track (kart) and Monza (race car) at
3, 2 and 1 m steps, for both methods; best of ``--repeat`` runs, one core.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from av4ev_cli.raceline import optimize  # noqa: E402
from av4ev_cli.resources import shipped_dir  # noqa: E402
from av4ev_cli.track import load_track  # noqa: E402
from av4ev_cli.track_import import import_tum_csv  # noqa: E402
from av4ev_cli.vehicle import load_vehicle  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared" / "data"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    kart = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    car = load_vehicle(REPO / "calibrations" / "race-car.yaml")
    cases = [("purdue-gp", load_track(shipped_dir("tracks") / "purdue-gp.yaml"), kart),
             ("Monza", import_tum_csv(SHARED / "tum-racetrack-database" / "tracks" / "Monza.csv"), car)]
    print(f"{'track':10} {'method':13} {'step':>5} {'N':>5} {'total_s':>8} {'prep_s':>7} {'qp_s':>7} "
          f"{'vel_s':>7} {'it':>3} {'ipm_it':>7} {'lap_s':>9} {'int_k2':>8} {'margin':>7}")
    optimize(cases[0][1], kart, 3.0)  # warm up imports and caches
    for name, track, veh in cases:
        for method in ("mincurv", "mincurv-iter"):
            for step in (3.0, 2.0, 1.0):
                best = None
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    res = optimize(track, veh, step, method, 0.3)
                    wall = time.perf_counter() - t0
                    if best is None or wall < best[0]:
                        best = (wall, res)
                wall, res = best
                t = res.times_s
                print(f"{name:10} {method:13} {step:5.1f} {len(res.alpha_m):5d} {res.solve_time_s:8.3f} "
                      f"{t['preprocess_s']:7.3f} {t['qp_s']:7.3f} {t['velocity_s']:7.3f} {res.stats.iterations:3d} "
                      f"{res.stats.ipm_iterations:7d} {res.line.lap_time_s:9.3f} {res.line.kappa_sq_integral:8.4f} "
                      f"{res.min_margin_m:7.3f}")


if __name__ == "__main__":
    main()
