"""``av4ev laps`` on a one-hour drive log (about 45 laps) against merely iterating over that log's messages.

Run: PYTHONPATH=. .venv/bin/python tests/benchmarks/bench_laps.py [--log FILE.mcap] [--laps 45]
Without --log it first makes the log: ``av4ev drive --mode pursuit --laps N --max-speed 5 --log ...`` in a
temporary folder (a few minutes). Then, in one run, it prints: the time to iterate over every message of the
log with the ``mcap`` reader (no decoding), the time of the whole analysis (``analyse``: read and decode the
poses, split the laps by drive's rule, align, delta against the best lap, the table) and their ratio.
Target (issue 19): the analysis takes at most 3 times as long as the iteration. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from av4ev_cli.analysis.analyse import LapsRequest, analyse
from av4ev_cli.resources import SearchPath


def make_log(folder: Path, laps: int) -> Path:
    from av4ev_cli.cli.app import main

    log = folder / "hour.mcap"
    t0 = time.perf_counter()
    code = main(["drive", "--mode", "pursuit", "--laps", str(laps), "--max-speed", "5", "--seed", "7",
                 "--log", str(log), "--json"])
    assert code == 0, code
    print(f"made {log} ({laps} laps) in {time.perf_counter() - t0:.0f} s")
    return log


def iterate(log: Path) -> tuple[float, int]:
    from mcap.reader import make_reader

    t0 = time.perf_counter()
    with open(log, "rb") as f:
        n = sum(1 for _ in make_reader(f).iter_messages())
    return time.perf_counter() - t0, n


def analysis(log: Path, folder: Path) -> tuple[float, int, float]:
    search = (SearchPath.default("tracks", folder, folder / "none"),
              SearchPath.default("calibrations", folder, folder / "none"))
    t0 = time.perf_counter()
    res = analyse(LapsRequest([log]), *search)
    run = res.runs[0]
    return time.perf_counter() - t0, len(run.laps), float(run.trace.t_s[-1] - run.trace.t_s[0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, help="an existing drive log (default: make one)")
    ap.add_argument("--laps", type=int, default=45)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        log = args.log or make_log(folder, args.laps)
        print(f"log: {log.stat().st_size / 1e6:.1f} MB")
        t_iter, n = iterate(log)
        t_laps, laps, span_s = analysis(log, folder)
        print(f"iterate over {n} messages with the mcap reader: {t_iter:.2f} s")
        print(f"av4ev laps analysis ({laps} laps, {span_s / 60:.1f} min of run): {t_laps:.2f} s")
        print(f"ratio: {t_laps / t_iter:.2f} (target <= 3)")


if __name__ == "__main__":
    main()
