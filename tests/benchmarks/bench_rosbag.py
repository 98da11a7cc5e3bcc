"""record-waypoints --bag on a rosbag2 recording against rosbags alone, in one run (issue 20's speed target).

Run: PYTHONPATH=.:tests/log .venv/bin/python tests/benchmarks/bench_rosbag.py [--laps N] [--repeat N]
Writes the original stack's recording of N Purdue laps (NavSatFix and AttEuler at 10 Hz each, from the RTK
survey in ../shared/data) in both storages (SQLite .db3, MCAP), then times, best of --repeat:

* rosbags: its Reader iterating the two topics and deserialising every message (the floor);
* source: av4ev's --bag source (the one reader interface: open, choose topics, decode, Fix and Heading items);
* command: the whole ``av4ev record-waypoints --bag`` (source + recorder + the track and CSV written).

Target: source and command at most 2x rosbags. Not collected by pytest (pyproject: norecursedirs).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "log"))
sys.path.insert(0, str(REPO / "tests"))

import _ros2_bags as bags  # noqa: E402
from conftest import SHARED, run_cli  # noqa: E402

TOPICS = ("/navsatfix", "/atteuler")


def with_rosbags(bag: Path) -> int:
    from rosbags.rosbag2 import Reader

    store = bags.typestore()
    n = 0
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in TOPICS]
        for conn, _, data in reader.messages(connections=conns):
            store.deserialize_cdr(data, conn.msgtype)
            n += 1
    return n


def with_source(bag: Path) -> int:
    from av4ev_cli.gnss import sources

    src = sources.bag(bag)
    n = sum(1 for _ in src)
    src.close()
    return n


def with_command(bag: Path, out: Path) -> int:
    r = run_cli(["record-waypoints", "--bag", bag, "-o", out, "--force", "--json"], cwd=out.parent)
    assert r.code == 0, r.err
    s = r.json()
    return int(s["accepted_fixes"] + s["rejected"]["no_fix"])


def best(fn, repeat: int) -> tuple[float, int]:
    times, n = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        times.append(time.perf_counter() - t0)
    return min(times), n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ("sqlite3", "mcap"):
            bag = bags.original_bag(Path(tmp) / storage, SHARED, storage, frames=0, laps=args.laps)
            with_source(bag)  # warm: imports, typestores
            t_ros, n_ros = best(lambda b=bag: with_rosbags(b), args.repeat)
            t_src, n_src = best(lambda b=bag: with_source(b), args.repeat)
            t_cmd, n_fix = best(lambda b=bag: with_command(b, Path(tmp) / "t.yaml"), args.repeat)
            print(f"{storage:8s} {n_ros} messages ({n_fix} fixes): rosbags {t_ros * 1e3:7.1f} ms "
                  f"({n_ros / t_ros:8.0f} msg/s) | source {t_src * 1e3:7.1f} ms ({t_src / t_ros:4.2f}x, {n_src} items) "
                  f"| record-waypoints {t_cmd * 1e3:7.1f} ms ({t_cmd / t_ros:4.2f}x)  target <= 2x")


if __name__ == "__main__":
    main()
