"""av4ev campaign on local worker processes: a 40-run campaign on 1 worker against 2 workers.

Run: PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_campaign.py [--runs 40] [--duration 10] [--repeat 3]
Prints the wall time of each and the speed-up (the issue's target: 2 workers at least 1.7 times as fast as one,
on a machine with 2 free cores). The runs: pursuit on purdue-gp, seeds 0..N-1, --duration S of simulated time
each (the whole lap is 82 s). Not collected by pytest (pyproject: norecursedirs = tests/benchmarks).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from av4ev_cli.campaign.campaign import CampaignRequest, finish, prepare


def timed(spec: Path, jobs: int) -> tuple[float, dict]:
    """(wall s, report) of the campaign on ``jobs`` worker processes (1: the processes' pool of one)."""
    prepared = prepare(CampaignRequest(spec, jobs=jobs), Path.cwd(), Path("/nonexistent-av4ev-config"))
    t0 = time.perf_counter()
    from av4ev_cli.campaign.executors import run_local

    # jobs=1 through a pool of one worker too, so both sides pay the same process start-up
    rows = list(run_local(prepared.plan, prepared.runs, jobs) if jobs > 1 else _pool_of_one(prepared))
    wall_s = time.perf_counter() - t0
    return wall_s, finish(prepared, rows, interrupted=False)


def _pool_of_one(prepared) -> list[dict]:
    """The runs on one worker process started as run_local starts its workers (the plan sent once)."""
    from concurrent.futures import ProcessPoolExecutor

    from av4ev_cli.campaign.executors import _run_in_worker, _worker

    with ProcessPoolExecutor(max_workers=1, initializer=_worker, initargs=(prepared.plan,)) as pool:
        return list(pool.map(_run_in_worker, prepared.runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="alternate 1 and 2 workers this many times; medians")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp) / "spec.yaml"
        spec.write_text(f"mode: pursuit\ntracks: [purdue-gp]\nseeds: 0..{args.runs - 1}\nlaps: 1\n"
                        f"duration_s: {args.duration:g}\n")
        print(f"{args.runs} runs of {args.duration:g} s simulated, pursuit on purdue-gp; "
              f"{len(os.sched_getaffinity(0))} cores available")
        ones, twos = [], []
        for _ in range(args.repeat):
            ones.append(timed(spec, 1))
            twos.append(timed(spec, 2))
    one_s, one = sorted(ones, key=lambda x: x[0])[len(ones) // 2]
    two_s, two = sorted(twos, key=lambda x: x[0])[len(twos) // 2]
    assert one["failed"] == two["failed"] == 0
    print(f"medians of {args.repeat}:")
    print(f"1 worker : {one_s:7.2f} s wall ({args.runs / one_s:.2f} runs/s)")
    print(f"2 workers: {two_s:7.2f} s wall ({args.runs / two_s:.2f} runs/s)")
    print(f"speed-up : {one_s / two_s:.2f}x (target >= 1.7x with 2 free cores)")


if __name__ == "__main__":
    main()
