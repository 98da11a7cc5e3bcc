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


class _DropsCtrlC:
    """A finaliser that takes a Ctrl-C: Python prints "Exception ignored" and drops it."""

    def __del__(self) -> None:
        raise KeyboardInterrupt


def test_a_ctrl_c_a_finaliser_drops_is_kept_for_the_next_loop(monkeypatch):
    import sys

    from av4ev_cli.interrupts import forget_swallowed, install_unraisable_hook, raise_swallowed

    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_type))
    previous = install_unraisable_hook()
    try:
        _DropsCtrlC()  # collected at once: the interrupt goes to the hook, not up the stack
        with pytest.raises(KeyboardInterrupt):
            raise_swallowed()
        raise_swallowed()  # raised once, then forgotten
        seen.clear()
        obj = _Other()
        del obj
        assert seen == [ValueError]  # anything else goes to the hook that was there
    finally:
        sys.unraisablehook = previous
        forget_swallowed()


class _Other:
    def __del__(self) -> None:
        raise ValueError("not an interrupt")


def test_the_drive_loop_stops_on_a_dropped_ctrl_c(cli, tmp_path, monkeypatch):
    """The kart is stopped by a Ctrl-C even when a finaliser dropped it: the next tick raises it."""
    from av4ev_cli import interrupts
    from av4ev_cli.drive import loop
    from av4ev_cli.log.info import log_info

    calls = {"n": 0}
    real = interrupts.raise_swallowed

    def dropped_before_tick_50() -> None:
        calls["n"] += 1
        if calls["n"] == 50:
            interrupts._swallowed.append(KeyboardInterrupt())
        real()

    monkeypatch.setattr(loop, "raise_swallowed", dropped_before_tick_50)
    result = cli("drive", "--mode", "pursuit", "--duration", "30", "--log", tmp_path / "r.mcap")
    assert result.code == 130 and calls["n"] == 50, result.err
    info = log_info(tmp_path / "r.mcap")
    assert info["complete"] and 0.9 < info["duration_s"] < 1.1  # 49 ticks at 50 Hz, then the stops
