"""The BNO055's heading zero on the kart: aligned once, then kept on the dual-antenna heading."""

from __future__ import annotations

import math

import numpy as np

from av4ev_cli.drive.kart_pose import ImuAlignment
from av4ev_cli.geo import wrap_pi


def test_first_heading_aligns_then_the_gyro_drift_is_followed():
    rng = np.random.default_rng(4)
    al = ImuAlignment(gain=0.02)
    zero = math.radians(137.0)  # the BNO055's arbitrary zero in IMU mode
    drift = math.radians(0.5)  # its gyro drifts 0.5 deg/s: 60 deg over a two-minute run
    errors = []
    for k in range(1200):  # 120 s of 10 Hz dual-antenna headings while the kart turns
        t = 0.1 * k
        true_yaw = wrap_pi(0.3 * t)
        rel = wrap_pi(true_yaw - zero + drift * t)  # what the BNO055 reads
        heading = wrap_pi(true_yaw + rng.normal(0.0, math.radians(0.3)))  # a 1 m baseline: ~0.3 deg noise
        al.dual_antenna(heading, rel)
        est = al.yaw(rel)
        assert est is not None
        errors.append(abs(wrap_pi(est - true_yaw)))
    assert al.by == "dual-antenna" and al.corrections == 1199 and al.rejected == 0
    # a filter with a 5 s time constant lags a 0.5 deg/s drift by about 2.5 deg; aligned once, the error
    # would grow to 60 deg
    assert math.degrees(max(errors[100:])) < 3.5
    assert math.degrees(float(np.mean(errors[100:]))) < 3.0


def test_a_wild_heading_is_not_used():
    al = ImuAlignment(gain=0.5, reject_rad=math.radians(20.0))
    al.dual_antenna(1.0, 0.2)
    assert al.offset_rad is not None and math.isclose(al.offset_rad, 0.8)
    al.dual_antenna(1.0 + math.radians(90.0), 0.2)  # multipath: 90 deg off
    assert math.isclose(al.offset_rad, 0.8) and al.rejected == 1
    al.dual_antenna(1.1, 0.2)  # 0.1 rad off: half of it taken
    assert math.isclose(al.offset_rad, 0.85)


def test_course_alignment_then_dual_antenna_corrections():
    al = ImuAlignment()
    assert al.yaw(0.5) is None  # no heading goes out before the first alignment
    al.align(math.pi - 0.01, -math.pi + 0.02, "gnss-course")  # across the +-pi seam
    assert al.by == "gnss-course" and abs(wrap_pi(al.yaw(-math.pi + 0.02) - (math.pi - 0.01))) < 1e-12
    al.dual_antenna(math.pi - 0.01, -math.pi + 0.02)
    assert al.corrections == 1 and al.by == "gnss-course"


def test_a_wrong_first_alignment_is_found_and_mended():
    """A first heading 40 deg off (multipath) would otherwise stay: every good heading after it is rejected."""
    al = ImuAlignment(gain=0.02, realign_after=30)
    al.dual_antenna(math.radians(40.0), 0.0)  # true yaw 0, relative 0: the zero is 40 deg off
    for _ in range(29):
        al.dual_antenna(0.0, 0.0)
    assert math.degrees(al.offset_rad) == 40.0 and al.rejected == 29  # not yet: 2.9 s of good headings
    al.dual_antenna(0.0, 0.0)
    assert al.offset_rad == 0.0 and al.realigned == 1 and al.by == "dual-antenna (again)"
    al.dual_antenna(0.01, 0.0)
    assert al.corrections == 1  # and it follows the headings again


def test_scattered_wild_headings_do_not_realign():
    al = ImuAlignment(realign_after=10)
    al.dual_antenna(0.0, 0.0)
    for k in range(40):  # multipath: far off, but all over the place
        al.dual_antenna(math.radians(60.0 + (k % 5) * 30.0), 0.0)
    assert al.offset_rad == 0.0 and al.realigned == 0 and al.rejected == 40
