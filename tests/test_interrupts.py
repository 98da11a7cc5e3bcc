"""Ctrl-C and SIGTERM held over a native library's callback: raised when the held block ends, never inside it."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from av4ev_cli.errors import Terminated
from av4ev_cli.interrupts import deliver, held


@pytest.fixture
def sigterm_delivers():
    old = signal.signal(signal.SIGTERM, lambda *_: deliver(Terminated()))
    yield
    signal.signal(signal.SIGTERM, old)


def test_outside_a_held_block_the_signal_raises_at_once(sigterm_delivers):
    with pytest.raises(Terminated):
        os.kill(os.getpid(), signal.SIGTERM)  # (Python runs the handler as os.kill returns)


def test_inside_a_held_block_it_is_raised_when_the_outermost_block_ends(sigterm_delivers):
    reached = []
    with pytest.raises(Terminated):
        with held:
            with held:
                os.kill(os.getpid(), signal.SIGTERM)
                reached.append("inner")
            reached.append("outer")  # the inner block's end is not the outermost
        reached.append("after")
    assert reached == ["inner", "outer"]
    assert held.depth == 0 and held.pending is None


def test_an_error_already_raised_in_the_block_gives_way_to_the_signal(sigterm_delivers):
    with pytest.raises(Terminated), held:
        os.kill(os.getpid(), signal.SIGTERM)
        raise ValueError("the block's own error")


def test_another_threads_block_does_not_hold_the_main_threads_signals(sigterm_delivers):
    inside, leave = threading.Event(), threading.Event()

    def worker() -> None:
        with held:
            inside.set()
            leave.wait(5)

    t = threading.Thread(target=worker)
    t.start()
    inside.wait(5)
    try:
        with pytest.raises(Terminated):
            os.kill(os.getpid(), signal.SIGTERM)
    finally:
        leave.set()
        t.join(5)
