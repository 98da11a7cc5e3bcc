"""The loop's clock: ticks at whole microseconds, paced to the wall clock only with --realtime."""

from __future__ import annotations

import time

from av4ev_cli.drive.tick_clock import TickClock


def test_ticks_are_whole_microseconds():
    clock = TickClock(30.0, realtime=False)
    assert clock.period_us == 33_333 and clock.period_s == 0.033333
    assert clock.t_s(3) == 3 * 33_333 / 1e6 and clock.t_s(0) == 0.0


def test_realtime_waits_for_the_wall_clock_and_work_is_timed():
    clock = TickClock(50.0, realtime=True)
    clock.start()
    clock.wait(0.1)
    assert clock.wall_s() >= 0.1
    fast = TickClock(50.0, realtime=False)
    fast.wait(10.0)  # returns at once
    assert fast.wall_s() < 1.0
    fast.work_started()
    time.sleep(0.01)
    assert fast.work_done() >= 0.01 and len(fast.latencies_s) == 1
