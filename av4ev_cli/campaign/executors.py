"""Who runs a campaign's runs: local worker processes (``--jobs N``) or a Dask distributed cluster
(``--dask tcp://HOST:8786``). Both yield the rows of :func:`~av4ev_cli.campaign.runs.run_one` as they finish;
the table (sorted by run) is the same whichever ran it, but for ``wall_time_s``.

Closing the iterator early (Ctrl-C in the caller) cancels the runs not started; the local workers ignore
SIGINT, so a run in progress finishes (or is dropped with its worker at exit).
"""

from __future__ import annotations

import os
import signal
from collections.abc import Generator, Sequence
from typing import Any

from av4ev_cli.campaign.runs import Plan, Run, run_one
from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.interrupts import raise_swallowed

CONNECT_TIMEOUT_S = 10.0  # --dask: how long to try the scheduler
EXTRA_HINT = "pip install '.[campaign]' in the av4ev checkout (or pip install 'av4ev-cli[campaign]')"


def require_extra(module: str, what: str) -> None:
    """InputError (exit 2, one line) naming the ``campaign`` extra when ``module`` is not installed."""
    import importlib.util

    if importlib.util.find_spec(module.split(".")[0]) is None:
        raise InputError(f"needs the campaign extra ({module} is not installed): {EXTRA_HINT}", what)


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


_plan: Plan | None = None  # a local worker's plan, sent once when it starts (not with every run)


def _worker(plan: Plan) -> None:
    """A local worker process: Ctrl-C is the parent's (it keeps the finished rows); one core each (OpenCV would
    start a thread per core in every worker for the camera and the perception of a reactive run)."""
    global _plan
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _plan = plan
    if plan.spec.mode == "reactive":
        import cv2

        cv2.setNumThreads(1)


def _run_in_worker(run: Run) -> dict[str, Any]:
    assert _plan is not None
    return run_one(_plan, run)


def run_local(plan: Plan, runs: Sequence[Run], jobs: int) -> Generator[dict[str, Any], None, None]:
    """The rows, in the order they finish, from ``jobs`` worker processes (1: in this process)."""
    if jobs == 1:
        for run in runs:
            raise_swallowed()
            yield run_one(plan, run)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_worker, initargs=(plan,))
    try:
        futures = [pool.submit(_run_in_worker, run) for run in runs]
        for future in as_completed(futures):
            raise_swallowed()  # (a Ctrl-C dropped by a finaliser, e.g. in Optuna's storage, still stops it)
            yield future.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def run_dask(plan: Plan, runs: Sequence[Run], address: str) -> Generator[dict[str, Any], None, None]:
    """The rows, in the order they finish, from the Dask scheduler at ``address`` (``tcp://HOST:8786``)."""
    require_extra("dask.distributed", "--dask")
    from dask.distributed import Client, as_completed

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise WorkFailed(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    try:
        shared = client.scatter(plan, broadcast=True)
        futures = client.map(run_one, [shared] * len(runs), runs, pure=False)
        try:
            for future in as_completed(futures):
                raise_swallowed()
                yield future.result()
        finally:
            client.cancel(futures)
    finally:
        client.close()
