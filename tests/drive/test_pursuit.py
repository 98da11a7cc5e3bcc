"""Adaptive pure pursuit: lookahead law, signed gamma, forward search with wrap, speed cap, CSV race lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import PursuitConfig
from av4ev_cli.drive.pursuit import Pursuit
from av4ev_cli.drive.race_line import RaceLine, read_raceline_csv
from av4ev_cli.errors import InputError


def circle(r=10.0, n=400, v=4.0) -> RaceLine:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return RaceLine(np.column_stack([r * np.cos(a), r * np.sin(a)]), np.full(n, v), True)


def straight(n=200) -> RaceLine:
    x = np.arange(n) * 0.5
    return RaceLine(np.column_stack([x, np.zeros(n)]), np.linspace(1, 5, n), False)


def test_lookahead_is_clipped_between_lmin_and_lmax():
    p = Pursuit(straight(), PursuitConfig())
    assert p.lookahead_m(0.0) == 2.0
    assert p.lookahead_m(2.5) == pytest.approx(3.5)
    assert p.lookahead_m(9.0) == 5.0


def test_gamma_is_signed():
    line = straight()
    left = Pursuit(line, PursuitConfig(kd=0.0))(0.0, -0.5, 0.0, 0.0, 0.0)  # line is to the left
    right = Pursuit(line, PursuitConfig(kd=0.0))(0.0, 0.5, 0.0, 0.0, 0.0)
    assert left.gamma_1pm > 0 and left.shaft_rad > 0
    assert right.gamma_1pm < 0 and right.shaft_rad < 0
    assert left.shaft_rad == pytest.approx(-right.shaft_rad)
    assert left.lookahead_m == pytest.approx(2.0, abs=1e-6)
    assert left.shaft_rad == pytest.approx(2.0 * 2 * 0.5 / 4.0)  # kp * 2y / L^2
    far = Pursuit(line, PursuitConfig(kd=0.0))(0.0, -1.5, 0.0, 0.0, 0.0)
    assert far.shaft_rad == pytest.approx(math.radians(55))  # clipped to the shaft limit


def test_steady_circle_command_matches_the_curvature():
    line = circle(10.0)
    p = Pursuit(line, PursuitConfig(kd=0.0, kp=1.0))
    out = p(10.0, 0.0, math.pi / 2, 5.0, 0.0)
    assert out.gamma_1pm == pytest.approx(0.1, rel=1e-3)  # on the arc, 2y/L^2 = 1/R exactly


def test_derivative_term_and_clip():
    p = Pursuit(straight(), PursuitConfig(kp=0.0, kd=1.0, dgamma_filter_s=0.0), max_shaft_rad=0.5)
    p(0.0, -0.5, 0.0, 0.0, 0.0)
    out = p(0.0, -1.0, 0.0, 0.0, 0.1)
    assert out.shaft_rad > 0
    out = p(0.0, -3.0, 0.0, 0.0, 0.2)
    assert out.shaft_rad == 0.5


def test_forward_search_wraps_on_a_closed_line():
    line = circle(10.0, n=100)
    p = Pursuit(line, PursuitConfig())
    p.last_index = 98
    j, pt = p.target(10.0, -0.3, 3.0)
    assert j < 10  # past the end, wrapped to the start
    assert math.hypot(pt[0] - 10.0, pt[1] + 0.3) == pytest.approx(3.0, abs=1e-6)
    # it does not jump backwards to the nearest point behind
    assert p.last_index in (98, 99, 0)


def test_target_speed_is_the_profile_at_the_lookahead_capped():
    line = straight()
    out = Pursuit(line, PursuitConfig())(10.0, 0.0, 0.0, 0.0, 0.0)
    j = out.target_index
    assert out.speed_mps == pytest.approx(line.v_mps[j])
    capped = Pursuit(line, PursuitConfig(), speed_cap_mps=1.5)(80.0, 0.0, 0.0, 0.0, 0.0)
    assert capped.speed_mps == 1.5


def test_profile_lap_time():
    line = circle(10.0, n=1000, v=4.0)
    assert line.lap_time_s() == pytest.approx(2 * math.pi * 10 / 4.0, rel=1e-3)
    assert line.lap_time_s(cap_mps=2.0) == pytest.approx(2 * math.pi * 10 / 2.0, rel=1e-3)


def test_read_tum_and_xyv_csv(tmp_path):
    tum = tmp_path / "rl.csv"
    tum.write_text("# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2\n"
                   "0; 0; 0; 0; 0; 3; 0\n1; 1; 0; 0; 0; 3.5; 0\n2; 1; 1; 0; 0; 4; 0\n3; 0; 0; 0; 0; 3; 0\n")
    line = read_raceline_csv(tum)
    assert line.n == 3 and line.v_mps.tolist() == [3.0, 3.5, 4.0]
    xyv = tmp_path / "wp.csv"
    xyv.write_text("0,0,1\n1,0,2\n1,1,3\n")
    assert read_raceline_csv(xyv).v_mps.tolist() == [1.0, 2.0, 3.0]
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,c\n")
    with pytest.raises(InputError, match="not a row of numbers"):
        read_raceline_csv(bad)
    with pytest.raises(InputError, match="not found"):
        read_raceline_csv(tmp_path / "missing.csv")
