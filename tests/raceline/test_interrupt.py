"""Ctrl-C and SIGTERM end a long race-line solve at once, whatever it is doing, and write nothing.

A real long solve (Spa, race car, 0.25 m: about a minute) in a subprocess, interrupted while
it loads, while it preprocesses, in the interior-point QPs, and inside OSQP's C code (the
interior-point method held to 2 iterations, so OSQP solves the QP alone for minutes).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import sigint_default

REPO = Path(__file__).resolve().parents[2]
RUN = "import sys; from av4ev_cli.cli.app import main; sys.exit(main(sys.argv[1:]))"
OSQP_ALONE = "import av4ev_cli.raceline.ipm as ipm; ipm.MAX_ITER = 2; " + RUN


@pytest.mark.parametrize("code,after_s,sig", [
    (RUN, 1.0, signal.SIGINT),  # loading and reading the track
    (RUN, 2.5, signal.SIGTERM),  # preprocessing
    (RUN, 5.0, signal.SIGINT),  # the interior-point QPs
    (RUN, 6.0, signal.SIGTERM),
    (OSQP_ALONE, 5.5, signal.SIGINT),  # inside OSQP (it catches SIGINT itself)
    (OSQP_ALONE, 5.5, signal.SIGTERM),  # inside OSQP (Python's handler waits for the C code)
], ids=["int-load", "term-preprocess", "int-ipm", "term-ipm", "int-osqp", "term-osqp"])
def test_signal_ends_a_long_solve(shared_data, tmp_path, code, after_s, sig):
    spa = shared_data / "tum-racetrack-database" / "tracks" / "Spa.csv"
    out = tmp_path / "spa.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "optimize-raceline", str(spa), "--vehicle", "race-car", "--step", "0.25",
         "-o", str(out), "--json"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default,
        env=dict(os.environ, PYTHONPATH=str(REPO), AV4EV_CONFIG_DIR=str(tmp_path / "cfg")))
    time.sleep(after_s)
    assert proc.poll() is None, "the solve ended before the signal: not a long solve"
    t0 = time.perf_counter()
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"still running 30 s after {sig.name}")
    took = time.perf_counter() - t0
    print(f"{sig.name} after {after_s} s: exit {proc.returncode} in {took:.3f} s")
    want_code, want_word = (130, "interrupted") if sig == signal.SIGINT else (143, "terminated")
    assert proc.returncode == want_code, stderr
    assert took < 3.0
    assert stderr.strip().splitlines()[-1] == want_word, stderr
    assert stdout == ""  # no JSON, and nothing OSQP's C code may print
    assert not out.exists() and list(tmp_path.glob("spa*")) == []


def test_a_signal_held_over_a_slice_is_delivered_when_it_returns():
    """The Ctrl-C that lands inside a slice of OSQP's C code waits, and is raised as the slice returns."""
    from av4ev_cli.raceline.mincurv import _signals_held

    reached_end = False
    with pytest.raises(KeyboardInterrupt), _signals_held():
        signal.pthread_kill(threading.main_thread().ident or 0, signal.SIGINT)  # to this thread, as a Ctrl-C is
        time.sleep(0.05)  # not raised here: held
        reached_end = True
    assert reached_end
