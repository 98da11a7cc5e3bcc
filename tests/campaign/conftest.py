"""Shared by the campaign and tune tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest


@pytest.fixture
def ctrl_c_on_the_third_run(monkeypatch: pytest.MonkeyPatch) -> tuple[list[int], Callable[[], None]]:
    """In-process runs (``--jobs 1``) raise KeyboardInterrupt when the third starts: (the runs finished before,
    a function that gives the real runs back)."""
    from av4ev_cli.campaign import executors

    real, seen = executors.run_one, []

    def interrupted_on_the_third(plan, run):
        if len(seen) == 2:
            raise KeyboardInterrupt
        seen.append(run.index)
        return real(plan, run)

    monkeypatch.setattr(executors, "run_one", interrupted_on_the_third)
    return seen, lambda: monkeypatch.setattr(executors, "run_one", real)
