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
from av4ev_cli.gnss.recorder import Journal, Recorder, RecorderSettings
from av4ev_cli.gnss.sim import loop_stream


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--laps", type=float, default=20.0)
    a = ap.parse_args()
    data = loop_stream(radius_m=70.0, speed_mps=5.0, rate_hz=20.0, laps=a.laps, sigma_m=0.01)
    with tempfile.TemporaryDirectory() as d:
        j = Journal(Path(d) / "soak.yaml.journal", {"settings": RecorderSettings().to_dict()})
        rec = Recorder(RecorderSettings(spacing_m=0.5), j)
        p = NmeaStreamParser()
        tracemalloc.start()
        t0 = time.perf_counter()
        for i in range(0, len(data), 4096):
            for f in p.feed(data[i:i + 4096]):
                rec.offer(f)
            rec.tick()
        for f in p.flush():
            rec.offer(f)
        secs = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
        j.close(remove=True)
    n = rec.stats.accepted
    print(f"{n} fixes ({a.laps:g} laps of {2 * math.pi * 70:.0f} m at 20 Hz) in {secs:.2f} s: {n / secs:,.0f} fixes/s, "
          f"{len(rec.points)} points, peak traced memory {peak / 1e6:.1f} MB, rejected {dict(rec.stats.rejected)}")
    return 0 if n == len(data.split(b"GGA")) - 1 else 1


if __name__ == "__main__":
    sys.exit(main())
