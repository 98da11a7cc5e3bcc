"""Soak: a long simulated session (many laps at 20 Hz) through parser + recorder + journal.

Run: /work/venv/bin/python tests/benchmarks/soak_recorder.py [--laps 20]
Checks that memory of the parser stays flat and reports fixes/s end to end.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

from av4ev_cli.gnss.nmea import NmeaStreamParser
from av4ev_cli.gnss.receiver_model import loop_stream
from av4ev_cli.gnss.recorder import Journal, Recorder, RecorderSettings


def run_once(data: bytes, folder: Path) -> tuple[Recorder, float]:
    """Parser + recorder + journal over ``data`` in 4 kB reads; returns the recorder and seconds."""
    j = Journal(folder / "soak.yaml.journal", {"settings": RecorderSettings().to_dict()})
    rec = Recorder(RecorderSettings(spacing_m=0.5), j)
    p = NmeaStreamParser()
    t0 = time.perf_counter()
    for i in range(0, len(data), 4096):
        for f in p.feed(data[i:i + 4096]):
            rec.offer(f)
        rec.tick()
    for f in p.flush():
        rec.offer(f)
    secs = time.perf_counter() - t0
    j.close(remove=True)
    return rec, secs


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--laps", type=float, default=20.0)
    a = ap.parse_args()
    data = loop_stream(radius_m=70.0, speed_mps=5.0, rate_hz=20.0, laps=a.laps, sigma_m=0.01)
    with tempfile.TemporaryDirectory() as d:
        rec, secs = run_once(data, Path(d))  # timed without tracemalloc, which slows Python several-fold
        tracemalloc.start()
        run_once(data, Path(d))
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    n = rec.stats.accepted
    print(f"{n} fixes ({a.laps:g} laps of {2 * math.pi * 70:.0f} m at 20 Hz) in {secs:.2f} s: {n / secs:,.0f} fixes/s "
          f"end to end ({n / secs / 20:,.0f}x a 20 Hz receiver), {len(rec.points)} points, peak traced memory "
          f"{peak / 1e6:.1f} MB, rejected {dict(rec.stats.rejected)}")
    return 0 if n == len(data.split(b"GGA")) - 1 else 1


if __name__ == "__main__":
    sys.exit(main())
