"""The localise stage: the EKF fed in time order, what it took (for the watchdog), and when it is localised."""

from __future__ import annotations

import math

import pytest

from av4ev_cli.drive.drive_config import EkfConfig
from av4ev_cli.drive.localise import Localiser, gnss_sigma_m
from av4ev_cli.drive.samples import GnssFix, ImuSample, McsFeedback

CFG = EkfConfig()


def fix(t_s: float, x_m: float, y_m: float = 0.0, quality: str = "rtk-fixed") -> GnssFix:
    return GnssFix(t_s, x_m, y_m, 0.02, quality)


def test_not_localised_until_a_fix_and_a_heading():
    loc = Localiser(CFG, (0.0, 0.0), gnss_max_age_s=0.5)
    p = loc([McsFeedback(0.0, 2.0, 0.0)], 0.02)
    assert not p.initialised and not p.localised and p.seen == [("mcs", 0.0)] and p.speed_mps == 2.0
    p = loc([fix(0.05, 10.0)], 0.06)
    assert p.initialised and not p.localised  # no heading yet
    assert p.seen == [("gnss", 0.05)] and (p.x_m, p.y_m) == pytest.approx((10.0 + 2.0 * 0.01, 0.0), abs=1e-9)
    p = loc([ImuSample(0.07, 0.0, 0.0)], 0.08)
    assert p.localised and p.seen == [("heading", 0.07)] and p.t_s == 0.08


def test_localised_only_while_the_last_fix_is_fresh():
    loc = Localiser(CFG, (0.0, 0.0), gnss_max_age_s=0.5)
    loc([fix(0.0, 0.0), ImuSample(0.0, 0.0, 0.0)], 0.0)
    assert loc([], 0.5).localised
    assert not loc([], 0.51).localised  # the fix is older than gnss_max_age_s
    assert loc([fix(0.52, 0.0)], 0.52).localised


def test_nan_samples_are_not_taken():
    loc = Localiser(CFG, (0.0, 0.0), gnss_max_age_s=0.5)
    p = loc([McsFeedback(0.0, math.nan, 0.0), fix(0.0, math.nan), ImuSample(0.0, math.nan, math.nan)], 0.02)
    assert p.seen == [] and not p.initialised and p.speed_mps == 0.0


def test_the_lever_arm_puts_the_pose_at_the_rear_axle():
    loc = Localiser(CFG, (0.3, 0.45), gnss_max_age_s=0.5)
    p = loc([ImuSample(0.0, 0.0, 0.0), fix(0.0, 10.3, 0.45)], 0.0)  # facing east: the antenna is ahead, left
    assert (p.x_m, p.y_m) == pytest.approx((10.0, 0.0), abs=1e-6)


def test_a_fix_far_off_is_gated_and_not_seen():
    loc = Localiser(CFG, (0.0, 0.0), gnss_max_age_s=0.5)
    loc([fix(0.0, 0.0), ImuSample(0.0, 0.0, 0.0)], 0.0)
    p = loc([fix(0.1, 50.0)], 0.1)
    assert p.seen == [] and p.x_m == pytest.approx(0.0, abs=1e-6) and loc.last_fix_t_s == 0.0


def test_sigma_by_fix_quality():
    assert [gnss_sigma_m(CFG, fix(0.0, 0.0, quality=q)) for q in ("rtk-fixed", "rtk-float", "gps", "dgps")] == [
        CFG.gnss_sigma_fixed_m, CFG.gnss_sigma_float_m, CFG.gnss_sigma_other_m, CFG.gnss_sigma_other_m]
