"""Fix quality: one scale for GGA, RMC mode, gpsd TPV, NavSatFix and sigma-only sources."""

import math

import pytest

from av4ev_cli.gnss.fix import (
    Fix,
    FixQuality,
    quality_from_gga,
    quality_from_gpsd,
    quality_from_navsatfix,
    quality_from_rmc_mode,
    quality_from_sigma,
)

Q = FixQuality


@pytest.mark.parametrize("gga,want", [(0, Q.NONE), (1, Q.GPS), (2, Q.DGPS), (3, Q.DGPS), (4, Q.RTK_FIXED),
                                      (5, Q.RTK_FLOAT), (6, Q.NONE), (7, Q.NONE), (8, Q.NONE), (9, Q.NONE),
                                      (None, Q.NONE)])
def test_gga_quality(gga, want):
    assert quality_from_gga(gga) is want


@pytest.mark.parametrize("mode,status,want", [(None, None, Q.NONE), (0, 3, Q.NONE), (1, 3, Q.NONE), (2, None, Q.GPS),
                                              (3, 0, Q.GPS), (3, 1, Q.GPS), (3, 2, Q.DGPS), (3, 3, Q.RTK_FIXED),
                                              (3, 4, Q.RTK_FLOAT), (3, 5, Q.NONE), (2, 8, Q.NONE)])
def test_gpsd_quality_numbers_differ_from_gga(mode, status, want):
    assert quality_from_gpsd(mode, status) is want


def test_order_and_labels():
    assert Q.NONE < Q.GPS < Q.DGPS < Q.RTK_FLOAT < Q.RTK_FIXED
    assert [q.label for q in Q] == ["none", "gps", "dgps", "rtk-float", "rtk-fixed"]
    assert Q.parse("RTK_fixed") is Q.RTK_FIXED
    with pytest.raises(ValueError):
        Q.parse("rtk")


def test_other_sources():
    assert quality_from_rmc_mode("R") is Q.RTK_FIXED and quality_from_rmc_mode("F") is Q.RTK_FLOAT
    assert quality_from_rmc_mode("N") is Q.NONE and quality_from_rmc_mode(None) is Q.NONE
    assert quality_from_navsatfix(-1, 0.01) is Q.NONE and quality_from_navsatfix(0, None) is Q.GPS
    assert quality_from_navsatfix(2, 0.02) is Q.RTK_FIXED and quality_from_navsatfix(2, 0.3) is Q.RTK_FLOAT
    assert quality_from_sigma(None) is Q.GPS and quality_from_sigma(0.01) is Q.RTK_FIXED
    assert quality_from_sigma(math.nan) is Q.GPS and quality_from_sigma(0.2) is Q.RTK_FLOAT


def test_has_position_never_from_empty_or_absurd():
    base = dict(time_s=1.0, alt_m=0.0, quality=Q.GPS)
    assert not Fix(lat_deg=None, lon_deg=None, **base).has_position
    assert not Fix(lat_deg=math.nan, lon_deg=1.0, **base).has_position
    assert not Fix(lat_deg=91.0, lon_deg=1.0, **base).has_position
    assert Fix(lat_deg=0.0, lon_deg=0.0, **base).has_position  # a real (0, 0) is allowed, an empty one is not
