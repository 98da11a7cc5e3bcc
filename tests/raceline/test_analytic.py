"""Analytic cases: circle (outer edge, lap time) and stadium (closed-form lap time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _helpers import circle_track, stadium_xy, vehicle

from av4ev_cli.raceline import line_metrics, optimize
from av4ev_cli.raceline.preprocess import default_step_m
from av4ev_cli.raceline.velocity import lap_time_s, velocity_profile
from av4ev_cli.track import Track

R, D = 50.0, 5.0
STADIUM_LAP_S = 26.5926  # two 100 m straights, r = 30 m, a = 5 m/s^2, v_max = 20 m/s (closed form)


def test_stadium_closed_form_is_what_the_test_says():
    v_c = math.sqrt(5 * 30)
    t_acc = (20 - v_c) / 5
    d_acc = (20**2 - v_c**2) / (2 * 5)
    straight = 2 * t_acc + (100 - 2 * d_acc) / 20
    assert 2 * (straight + math.pi * 30 / v_c) == pytest.approx(STADIUM_LAP_S, abs=5e-5)


@pytest.fixture(scope="module")
def circle_results():
    tr = circle_track(R, D)
    veh = vehicle(width_m=1.0, a_mps2=5.0, v_max_mps=100.0)
    return tr, veh, {m: optimize(tr, veh, 1.0, m, 0.3) for m in ("mincurv", "mincurv-iter")}


def test_circle_iterative_ends_on_outer_edge(circle_results):
    _, _, res = circle_results
    r = np.hypot(*res["mincurv-iter"].line.xy_m.T)
    outer = R + D - 0.5 - 0.3
    assert np.abs(r - outer).max() < 0.01


def test_circle_one_shot_leans_inside(circle_results):
    _, _, res = circle_results
    r = np.hypot(*res["mincurv"].line.xy_m.T)
    assert np.abs(r - (R - D + 0.5 + 0.3)).max() < 0.01  # the linearisation bias the issue describes


def test_circle_lap_time_matches_closed_form(circle_results):
    _, _, res = circle_results
    for m, rr in res.items():
        r = float(np.mean(np.hypot(*rr.line.xy_m.T)))
        assert rr.line.lap_time_s == pytest.approx(2 * math.pi * math.sqrt(r / 5.0), rel=5e-3), m


def test_circle_integral_order(circle_results):
    _, _, res = circle_results
    one, it = res["mincurv"], res["mincurv-iter"]
    assert it.line.kappa_sq_integral <= one.line.kappa_sq_integral
    assert one.line.kappa_sq_integral < one.centerline.kappa_sq_integral * 1.2  # inner edge: 1/r > 1/R
    assert it.line.kappa_sq_integral < it.centerline.kappa_sq_integral


@pytest.mark.parametrize("offset", [0.25, 0.5])
def test_stadium_lap_time_at_default_step(offset):
    length = 200 + 2 * math.pi * 30
    step = default_step_m(length)
    n = int(round(length / step))
    h = length / n
    s = (np.arange(n) + offset) * h
    kappa = np.where((s % (length / 2)) < 100, 0.0, 1 / 30)
    v, _ = velocity_profile(kappa, np.full(n, h), vehicle(a_mps2=5.0, v_max_mps=20.0), 20.0, True)
    assert lap_time_s(v, np.full(n, h), True) == pytest.approx(STADIUM_LAP_S, rel=1e-3)


@pytest.mark.parametrize("step", [2.0, 3.0])
def test_stadium_coarse_step_stays_close(step):
    length = 200 + 2 * math.pi * 30
    n = int(round(length / step))
    h = length / n
    s = (np.arange(n) + 0.5) * h
    kappa = np.where((s % (length / 2)) < 100, 0.0, 1 / 30)
    v, _ = velocity_profile(kappa, np.full(n, h), vehicle(a_mps2=5.0, v_max_mps=20.0), 20.0, True)
    assert lap_time_s(v, np.full(n, h), True) == pytest.approx(STADIUM_LAP_S, rel=3e-3)


STADIUM_LENGTH_M = 200 + 2 * math.pi * 30


def _stadium_track(spacing_m: float, start_m: float, even: bool) -> Track:
    """Stadium points ``spacing_m`` apart from ``start_m`` (even: n points evenly round; else a short last gap)."""
    length = STADIUM_LENGTH_M
    if even:
        n = int(round(length / spacing_m))
        s = start_m + np.arange(n) * (length / n)
    else:
        s = start_m + np.arange(0.0, length - 1e-9, spacing_m)
    xy = stadium_xy(s)
    return Track("stadium", xy, np.full(len(xy), 5.0), np.full(len(xy), 5.0), True)


@pytest.mark.parametrize("even", [True, False], ids=["even", "short-last-gap"])
@pytest.mark.parametrize("start_m", [0.0, 0.3, 47.1, 101.3, 333.3])
@pytest.mark.parametrize("spacing_m", [0.1, 0.25, 0.5, 1.0, 2.0])
def test_stadium_centerline_through_pipeline(spacing_m, start_m, even):
    """Input every 0.1..2 m from any start, nodes at the default 1 m: the centre line's lap within 0.1 %.

    Measured: within 0.01 % (with the spline's own curvature: +0.47..+1.06 %)."""
    tr = _stadium_track(spacing_m, start_m, even)
    veh = vehicle(a_mps2=5.0, v_max_mps=20.0)
    res = optimize(tr, veh, None, "mincurv-iter", 0.3)
    assert res.ref.step_m == pytest.approx(1.0, abs=0.01)
    assert res.centerline.length_m == pytest.approx(STADIUM_LENGTH_M, rel=1e-4)  # chords at ~1 m
    assert res.centerline.lap_time_s == pytest.approx(STADIUM_LAP_S, rel=1e-3)
    assert np.abs(res.centerline.kappa_radpm).max() <= 1 / 30 * 1.005  # no overshoot at the joins (was +13 %)
    assert res.line.lap_time_s < res.centerline.lap_time_s
    assert res.line.kappa_sq_integral < res.centerline.kappa_sq_integral


@pytest.mark.parametrize("step_m", [0.5, 2.0, 3.0])
def test_stadium_centerline_other_steps(step_m):
    """Through the pipeline at other node spacings (1 m input, short last gap): within 0.1 % too."""
    res = optimize(_stadium_track(1.0, 13.7, False), vehicle(a_mps2=5.0, v_max_mps=20.0), step_m, "mincurv-iter", 0.3)
    assert res.centerline.lap_time_s == pytest.approx(STADIUM_LAP_S, rel=1e-3)


def test_velocity_closed_loop_consistent_and_within_limits():
    tr = circle_track(40.0, 4.0)
    veh = vehicle(a_mps2=4.0, v_max_mps=30.0)
    xy = stadium_xy(np.linspace(0, 388.4955, 777)[:-1])
    m = line_metrics(xy, 388.4955 / 776, True, veh, 30.0)
    v, ax = m.v_mps, m.ax_mps2
    assert np.all(np.abs(ax) <= 4.0 + 1e-6)
    assert np.all(v**2 * np.abs(m.kappa_radpm) <= 4.0 + 1e-6)
    # closing segment obeys the same limits as every other one
    assert abs(v[0] ** 2 - v[-1] ** 2) / (2 * m.ds_m[-1]) <= 4.0 + 1e-6
    assert tr.closed
