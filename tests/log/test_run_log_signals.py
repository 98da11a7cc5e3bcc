"""A SIGTERM that lands while the Foxglove SDK writes the log (inside LogFile.write, its callback) is raised
after the write, and the log still closes whole: it used to fail the SDK's writer for good (exit 1, unfinished)."""

from __future__ import annotations

import os
import signal

from av4ev_cli.errors import Terminated
from av4ev_cli.interrupts import deliver
from av4ev_cli.log import log_file
from av4ev_cli.log.info import log_info
from av4ev_cli.log.run_log import RunLog


def test_sigterm_inside_the_sdk_write_is_raised_after_it_and_the_log_closes_whole(tmp_path, monkeypatch):
    old = signal.signal(signal.SIGTERM, lambda *_: deliver(Terminated()))
    writes = {"n": 0}
    real_write = log_file.LogFile.write

    def write_and_signal(self, data):  # the signal arrives in the middle of the SDK's write callback
        writes["n"] += 1
        if writes["n"] == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return real_write(self, data)

    monkeypatch.setattr(log_file.LogFile, "write", write_and_signal)
    path = tmp_path / "run.mcap"
    log = RunLog(path, {"mode": "pursuit"}, t0_ns=0, flush_s=0.0)
    raised_at = None
    try:
        for k in range(2000):
            try:
                log.pose(k * 0.02, 0.1 * k, 0.0, 0.0)
                log.maybe_flush()  # flush_s 0: the SDK writes a chunk through LogFile.write every tick
            except Terminated:
                raised_at = k
                break
    finally:
        log.close()
        signal.signal(signal.SIGTERM, old)
    assert writes["n"] >= 3 and raised_at is not None  # raised, by a RunLog method, once the SDK had returned
    info = log_info(path)
    assert info["complete"] and info["error"] is None
    poses = next(r["messages"] for r in info["channels"] if r["topic"] == "/ekf/pose")
    assert poses == raised_at + 1  # every pose logged before the signal is in the closed log
