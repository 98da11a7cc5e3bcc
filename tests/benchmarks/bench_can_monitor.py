"""can-monitor replay throughput: 300,000 4-byte frames from a .blf, read, counted and decoded.

Run: PYTHONPATH=. /work/venv/bin/python tests/benchmarks/bench_can_monitor.py [--frames N] [--repeat N]
Prints frames/s for: python-can's BLF reader alone, and the monitor's replay loop (read + count every
frame + decode the last frame per ID at each 5 Hz tick + the final snapshot), best of N runs.
Target: >= 90,000 frames/s on one core. Not collected by pytest (pyproject: norecursedirs = tests/benchmarks).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import can

from av4ev_cli.links.can_logs import ReplayStats, read_log
from av4ev_cli.links.can_monitor import run_replay
from av4ev_cli.links.can_stats import BusStats
from av4ev_cli.links.dbc import load_dbc


def make_blf(path: Path, n: int) -> None:
    """n frames at 12,600 frames/s (a saturated 1 Mbit/s bus of 4-byte frames), the kart's five IDs."""
    w = can.BLFWriter(str(path))
    for i in range(n):
        w.on_message_received(can.Message(timestamp=1_700_000_000 + i / 12600, arbitration_id=0x100 + i % 5,
                                          is_extended_id=False, data=bytes([i % 111, 0, 0, 1])))
    w.stop()


def run_once(path: Path, spec) -> tuple[float, float, int, int]:
    t0 = time.perf_counter()
    n_read = sum(1 for _ in can.BLFReader(str(path)))
    t_read = time.perf_counter() - t0
    stats = BusStats(spec, 1_000_000)
    rs = ReplayStats()
    ticks = []
    t0 = time.perf_counter()
    end = run_replay(read_log(path, rs), stats, on_tick=lambda s: ticks.append(s.frames), replay_stats=rs)
    t_mon = time.perf_counter() - t0
    assert end.snapshot.frames == n_read and all(r.last is not None for r in end.snapshot.rows)
    return t_read, t_mon, n_read, len(ticks)


def decode_every_frame(path: Path, spec) -> tuple[float, int]:
    """What --log .mcap pays on top: cantools decoding of every frame, through the (ID, payload) cache."""
    frames = list(can.BLFReader(str(path)))
    t0 = time.perf_counter()
    n = sum(1 for m in frames if spec.decode(m.arbitration_id, bytes(m.data)) is not None)
    return time.perf_counter() - t0, n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=300_000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    spec = load_dbc()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.blf"
        make_blf(path, a.frames)
        best_read = best_mon = float("inf")
        for _ in range(a.repeat):
            t_read, t_mon, n, ticks = run_once(path, spec)
            best_read, best_mon = min(best_read, t_read), min(best_mon, t_mon)
        print(f"frames: {n}  ({path.stat().st_size / 1e6:.1f} MB .blf)")
        print(f"python-can BLFReader alone:            {n / best_read:10,.0f} frames/s")
        print(f"can-monitor replay (read+count+decode): {n / best_mon:10,.0f} frames/s   "
              f"({best_mon:.2f} s, {ticks} draw ticks; target >= 90,000/s)")
        t_dec, n_dec = min(decode_every_frame(path, spec) for _ in range(a.repeat))
        print(f"decode every frame (cantools + cache):  {n_dec / t_dec:10,.0f} frames/s")


if __name__ == "__main__":
    main()
