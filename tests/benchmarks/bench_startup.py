"""Whole-process start-up times of ``av4ev`` commands, best of N (issue 9 targets).

Run: PYTHONPATH=$PWD python tests/benchmarks/bench_startup.py [N]

Prints one line per command: best, median and the target, in seconds. Each run is
a fresh ``python -m av4ev_cli`` process from an empty folder (so nothing is cached
in the process; the OS file cache is warm after the first run).

Bytecode: ``pip install`` compiles every module to ``.pyc``, so an installed av4ev
never compiles its own source at start-up. A source checkout under
``PYTHONDONTWRITEBYTECODE=1`` (set on this machine) would recompile all of it on every
run, about 40 ms. The subprocesses therefore get a bytecode cache in a temporary
folder (``PYTHONPYCACHEPREFIX``), filled by one untimed warm-up run of each command.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from av4ev_cli.errors import ExitStatus

REPO = Path(__file__).resolve().parents[2]

CASES = [  # (arguments, target in seconds)
    (["--help"], 0.15),
    (["--version"], 0.15),
    (["track", "show", "purdue-gp", "--json"], 0.3),
    (["optimize-raceline", "purdue-gp", "--method", "mincurv-iter", "-o", "{out}/x.csv", "--force"], 0.7),
]


def _time_once(args: list[str], cwd: Path) -> float:
    env = dict(os.environ, PYTHONPATH=str(REPO), AV4EV_CONFIG_DIR=str(cwd / "cfg"), COLUMNS="100",
               PYTHONPYCACHEPREFIX=str(cwd / "pycache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "av4ev_cli", *args], cwd=cwd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != ExitStatus.OK:
        raise SystemExit(f"av4ev {' '.join(args)} failed ({r.returncode}): {r.stderr.strip()}")
    return dt


def main(n: int = 7) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        accepts_force = "--force" in subprocess.run(
            [sys.executable, "-m", "av4ev_cli", "optimize-raceline", "--help"], cwd=cwd, capture_output=True, text=True,
            env=dict(os.environ, PYTHONPATH=str(REPO), COLUMNS="200")).stdout
        print(f"av4ev start-up, whole process, best of {n} (python {sys.version.split()[0]}, {os.cpu_count()} cpus)")
        for args, target in CASES:
            argv = [a.format(out=tmp) for a in args if accepts_force or a != "--force"]
            _time_once(argv, cwd)  # warm-up: fills the bytecode cache
            times = []
            for _ in range(n):
                (cwd / "x.csv").unlink(missing_ok=True)
                times.append(_time_once(argv, cwd))
            best = min(times)
            label = " ".join(a.replace(tmp, ".") for a in argv)
            print(f"  {label:<75} best {best:6.3f} s  median {statistics.median(times):6.3f} s  "
                  f"target {target:.2f} s  {'ok' if best <= target else 'OVER'}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 7)
