"""Follow-the-gap: gaps, unseen space blocked, the errata speed law, no gap -> stop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import FtgConfig
from av4ev_cli.drive.ftg import follow_the_gap, free_ranges, largest_gap
from av4ev_cli.perception.scan import ray_angles_rad

A = ray_angles_rad()
MAX = math.radians(55)


def test_largest_gap():
    assert largest_gap(np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)) == (4, 7)
    assert largest_gap(np.zeros(5, bool)) == (-1, -1)
    assert largest_gap(np.ones(4, bool)) == (0, 4)


def test_unseen_counts_as_blocked():
    r = np.full(361, np.nan)
    r[100:150] = 10.0
    assert (free_ranges(r)[:100] == 0).all()
    g = follow_the_gap(r, A, FtgConfig(), 2.0, MAX)
    assert g.found and (g.start, g.end) == (100, 150)


def test_straight_ahead_gap_goes_straight_at_vmax():
    r = np.full(361, 1.0)
    r[130:231] = 20.0  # symmetric about ray 180 (0 rad)
    g = follow_the_gap(r, A, FtgConfig(), 2.0, MAX)
    assert g.middle == 180 and g.shaft_rad == pytest.approx(0.0)
    assert g.speed_mps == pytest.approx(5.0)


def test_turning_slows_down_symmetrically_and_is_clipped():
    cfg = FtgConfig()
    r = np.full(361, 1.0)
    r[200:221] = 20.0  # middle at ray 210: +15 deg at the wheels, 30 deg at the shaft
    left = follow_the_gap(r, A, cfg, 2.0, MAX)
    right = follow_the_gap(r[::-1], A, cfg, 2.0, MAX)
    assert left.shaft_rad == pytest.approx(math.radians(30))
    assert right.shaft_rad == pytest.approx(-math.radians(30))
    expect = 5.0 - math.radians(30) / 1.0 * 3.0
    assert left.speed_mps == pytest.approx(expect) and right.speed_mps == pytest.approx(expect)
    r2 = np.full(361, 1.0)
    r2[340:361] = 20.0  # far left: the shaft clips at 55 deg, the speed at vmin
    g = follow_the_gap(r2, A, cfg, 2.0, MAX)
    assert g.shaft_rad == pytest.approx(MAX)
    assert 2.0 <= g.speed_mps < 5.0
    assert follow_the_gap(r2, A, cfg.model_copy(update={"deltamax_rad": 0.5}), 2.0, MAX).speed_mps == 2.0


def test_no_gap_stops():
    g = follow_the_gap(np.full(361, 2.0), A, FtgConfig(), 2.0, MAX)
    assert not g.found and g.speed_mps == 0.0
