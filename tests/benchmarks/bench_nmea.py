"""NMEA parser throughput on the real u-blox ZED-F9P capture (NMEA mixed with UBX binary).

Run: /work/venv/bin/python tests/benchmarks/bench_nmea.py [CAPTURE] [--repeat N]
Prints framed sentences per second, fixes per second and MB/s, best of N runs.
Not collected by pytest (pyproject: norecursedirs = tests/benchmarks).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from av4ev_cli.gnss.nmea import NmeaStreamParser

HERE = Path(__file__).resolve()
DEFAULT = next((p for p in (HERE.parents[3] / "shared/data/nmea/ublox-zed-f9p_hpg1.11.log",
                            Path("/work/shared/data/nmea/ublox-zed-f9p_hpg1.11.log")) if p.is_file()), None)


def run_once(data: bytes, chunk: int) -> tuple[float, int, int]:
    p = NmeaStreamParser()
    n_fix = 0
    t0 = time.perf_counter()
    for i in range(0, len(data), chunk):
        for _ in p.feed(data[i:i + chunk]):
            n_fix += 1
    for _ in p.flush():
        n_fix += 1
    return time.perf_counter() - t0, p.stats.sentences, n_fix


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("capture", nargs="?", type=Path, default=DEFAULT)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--chunk", type=int, default=4096, help="bytes per feed() call (a serial read)")
    a = ap.parse_args()
    if a.capture is None or not a.capture.is_file():
        print("capture not found; pass its path", file=sys.stderr)
        return 2
    data = a.capture.read_bytes()
    best = min(run_once(data, a.chunk) for _ in range(max(1, a.repeat)))
    secs, sentences, fixes = best
    print(f"{a.capture.name}: {len(data) / 1e6:.2f} MB, {sentences} sentences, {fixes} fixes, "
          f"{secs * 1e3:.1f} ms (best of {a.repeat}, {a.chunk}-byte chunks)")
    print(f"{sentences / secs:,.0f} sentences/s  {fixes / secs:,.0f} fixes/s  {len(data) / secs / 1e6:.1f} MB/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
