"""Preflight's observers, fed what a link would hand them: what counts in the window and what does not."""

from __future__ import annotations

import datetime as dt
import time

import can
import numpy as np
import pytest

from av4ev_cli.gnss.fix import Fix, FixQuality
from av4ev_cli.gnss.heading import Heading
from av4ev_cli.links import can_monitor
from av4ev_cli.links.bno055_protocol import Motion
from av4ev_cli.links.dbc import load_dbc
from av4ev_cli.links.mcs_protocol import Report
from av4ev_cli.links.wire import WireStats
from av4ev_cli.preflight.observers import (
    NEUTRAL_SETTLE_S,
    CanObserver,
    FrameObserver,
    GnssObserver,
    ImuObserver,
    McsObserver,
    utc_seconds,
)


def test_mcs_echoes_count_only_once_the_neutral_has_settled():
    m = McsObserver()
    m(1.0, Report(0.0, 0.02, "info"))
    m(1.0, Report(0.3, 2.0, "cmmd"))  # before any neutral went out: another program's command, not counted
    m.neutral_from = 10.0
    m(10.0 + NEUTRAL_SETTLE_S / 2, Report(0.3, 2.0, "cmmd"))  # the MCS still echoes the old command
    m(10.0 + NEUTRAL_SETTLE_S, Report(0.0, 0.0, "cmmd"))
    m(10.5, Report(0.01, 0.0, "info"))
    assert m.info_speeds == [0.02, 0.0] and m.echoes == [(0.0, 0.0)]
    assert (m.bytes_in, m.good_frames, m.error) == (0, 0, None)  # no link statistics yet
    m.stats = WireStats("mcs", frames=4, counts={"bytes_in": 140}, last_error="SerialException: gone")
    assert (m.bytes_in, m.good_frames, m.error) == (140, 4, "SerialException: gone")


def test_gnss_fixes_are_timed_from_the_window_and_begin_forgets():
    g = GnssObserver()
    g.begin(100.0)
    when = dt.datetime.now(dt.UTC).isoformat()
    g(100.0, Fix(None, None, None, None, FixQuality.NONE))  # no position: not a fix of the window
    g(100.5, Fix(None, 40.0, -86.0, 180.0, FixQuality.RTK_FIXED, diff_age_s=1.2, utc=when))
    g(100.6, Heading(12.0, "HDT"))
    assert [t for t, _ in g.obs.fixes] == [0.5] and g.obs.diff_ages_s == [1.2] and g.obs.headings == 1
    assert abs(g.obs.clock_offsets_s[0]) < 5.0
    g.begin(200.0)  # the corrections began to flow: what came before does not count
    assert g.obs.fixes == [] and g.obs.headings == 0
    assert utc_seconds("12:00:00") is None and utc_seconds("2024-06-01T12:00:00Z") == pytest.approx(1717243200.0)


def test_frames_frozen_dark_and_timed():
    f = FrameObserver()
    f.begin(5.0)
    grey = np.full((40, 40, 3), 120, np.uint8)
    f(5.1, grey)
    f(5.2, grey.copy())  # the same picture again: a frozen camera
    f(5.3, np.zeros((40, 40, 3), np.uint8))
    assert f.times == pytest.approx([0.1, 0.2, 0.3]) and f.new_frames == 2
    assert f.dark == [0.0, 0.0, 1.0] and f.bright == [0.0, 0.0, 0.0] and f.last_frame is not None


def test_imu_rates_and_the_mode():
    i = ImuObserver(mode_ok=False)
    i(0.0, Motion(10.0, 0.0, 0.0, (0.0, 0.0, 1.0)))
    assert i.rates == [pytest.approx(np.radians(1.0))] and not i.mode_ok and i.calibration is None


def test_can_counts_the_monitors_way_and_says_when_the_interface_keeps_failing(monkeypatch):
    monkeypatch.setattr(can_monitor, "GIVE_UP_ERRORS", 3)
    c = CanObserver(load_dbc(), 50000, "slcan")
    now = time.time()
    for k in range(5):
        c.counter(0.0, can.Message(timestamp=now + 0.2 * k, arbitration_id=0x101, data=bytes(1), is_extended_id=False))
    assert c.error is None
    for _ in range(3):
        c.counter.on_error(can.CanOperationError("unplugged"))
    assert c.error == "the CAN interface keeps failing (CanOperationError: unplugged); stopped"
    c.close()
    assert c.snapshot is not None and c.snapshot.frames == 5 and c.snapshot.dropped == 3
