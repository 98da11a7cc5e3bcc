"""Node curvature: exact on circles, second order on smooth curves, no ringing at jumps; the jump split."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _helpers import stadium_xy, vehicle

from av4ev_cli.raceline import line_metrics
from av4ev_cli.raceline.preprocess import JUMP_REFINE_POINTS, refine_at_jumps
from av4ev_cli.raceline.spline import curvature, curvature_jumps, node_curvature, spline_derivatives
from av4ev_cli.raceline.velocity import lap_time_s, velocity_profile

STADIUM_LENGTH_M = 200 + 2 * math.pi * 30
STADIUM_LAP_S = 26.5926
JOINS_M = np.array([100.0, 100 + 30 * math.pi, 200 + 30 * math.pi, STADIUM_LENGTH_M])


def _node_kappa(xy: np.ndarray, h_m: float, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    d1, d2 = spline_derivatives(xy, h_m, closed)
    return node_curvature(xy, curvature(d1, d2), closed)


def _stadium_kappa(s_m: np.ndarray) -> np.ndarray:
    return np.where((np.asarray(s_m) % (STADIUM_LENGTH_M / 2)) < 100.0, 0.0, 1 / 30)


def _to_stadium_m(xy: np.ndarray) -> np.ndarray:
    """Distance from points to the stadium: 30 m from the segment (0, 0)-(100, 0)."""
    x = np.clip(xy[:, 0], 0.0, 100.0)
    return np.abs(np.hypot(xy[:, 0] - x, xy[:, 1]) - 30.0)


@pytest.mark.parametrize("radius_m, n", [(5.0, 37), (30.0, 200), (1000.0, 50)])
@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_curvature_is_exact(radius_m, n, clockwise):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.3
    xy = np.column_stack([radius_m * np.cos(th), radius_m * np.sin(th)]) + [123.4, -56.7]
    if clockwise:
        xy = xy[::-1]
    h = 2 * np.pi * radius_m / n
    kappa, split = _node_kappa(xy, h, True)
    sign = -1.0 if clockwise else 1.0
    assert kappa == pytest.approx(np.full(n, sign / radius_m), rel=1e-9)  # the spline alone: +(h/R)^2/12
    assert np.all(split == 0.5)
    m = line_metrics(xy, h, True, vehicle(a_mps2=5.0, v_max_mps=100.0), 100.0)
    assert m.kappa_radpm == pytest.approx(np.full(n, sign / radius_m), rel=1e-9)
    assert m.kappa_sq_integral == pytest.approx(m.length_m / radius_m**2, rel=1e-9)


def _ellipse(n: int, even_arc: bool, a_m: float = 60.0, b_m: float = 30.0) -> tuple[np.ndarray, float, np.ndarray]:
    """n nodes on an ellipse (evenly in arc length, or evenly in the angle parameter), step, exact curvature."""
    t = np.linspace(0, 2 * np.pi, 100001)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(a_m * np.cos(t)), np.diff(b_m * np.sin(t))))])
    tn = np.interp(np.arange(n) * s[-1] / n, s, t) if even_arc else np.arange(n) * 2 * np.pi / n
    xy = np.column_stack([a_m * np.cos(tn), b_m * np.sin(tn)])
    k = a_m * b_m / (a_m**2 * np.sin(tn) ** 2 + b_m**2 * np.cos(tn) ** 2) ** 1.5
    return xy, s[-1] / n, k


@pytest.mark.parametrize("even_arc", [True, False], ids=["even-arc", "uneven-spacing"])
def test_smooth_curve_is_second_order(even_arc):
    errors = []
    for n in (150, 300, 600):
        xy, h, k = _ellipse(n, even_arc)
        kappa, split = _node_kappa(xy, h, True)
        assert np.all(split == 0.5)  # smooth: no jumps found
        errors.append(np.abs(kappa - k).max())
    assert errors[0] < 5e-4  # 1/30 .. 1/120 at ~2 m
    for coarse, fine in zip(errors[:-1], errors[1:], strict=True):
        assert coarse / fine == pytest.approx(4.0, rel=0.1)


def _join_split(s_m: np.ndarray, h_m: float) -> np.ndarray:
    """Exact split of 1 m-ish stadium segments starting at ``s_m``: the part before the join, 0.5 elsewhere."""
    split = np.full(len(s_m), 0.5)
    for join in JOINS_M:
        i = int(np.flatnonzero((s_m < join + 1e-9) & (join <= s_m + h_m + 1e-9))[0])
        split[i] = min(max((join - s_m[i]) / h_m, 0.0), 1.0)
    return split


@pytest.mark.parametrize("phase", [0.05, 0.3, 0.5, 0.77, 0.95])
def test_stadium_nodes_exact_without_ringing(phase):
    """Nodes on the stadium itself: every node gets its own piece's curvature; the split finds the join."""
    n = 388
    h = STADIUM_LENGTH_M / n
    s = (np.arange(n) + phase) * h
    kappa, split = _node_kappa(stadium_xy(s), h, True)
    assert kappa == pytest.approx(_stadium_kappa(s), abs=1e-9)  # the spline alone overshoots by 13 %
    exact = _join_split(s, h)
    assert np.flatnonzero(split != 0.5).tolist() == np.flatnonzero(exact != 0.5).tolist()
    assert split == pytest.approx(exact, abs=2e-3)


@pytest.mark.parametrize("phase", np.linspace(0.05, 0.95, 10))
def test_split_makes_the_stadium_lap_phase_independent(phase):
    """Exact curvature at 1 m nodes: half-and-half segments are up to +0.2 % off, split at the joins 0.01 %."""
    n = 388
    h = STADIUM_LENGTH_M / n
    s = (np.arange(n) + phase) * h
    kappa, ds = _stadium_kappa(s), np.full(n, h)
    veh = vehicle(a_mps2=5.0, v_max_mps=20.0)
    v, _ = velocity_profile(kappa, ds, veh, 20.0, True, split=_join_split(s, h))
    assert lap_time_s(v, ds, True) == pytest.approx(STADIUM_LAP_S, rel=1e-4)
    v, _ = velocity_profile(kappa, ds, veh, 20.0, True)
    assert lap_time_s(v, ds, True) == pytest.approx(STADIUM_LAP_S, rel=2.5e-3)


def test_split_profile_keeps_the_limits():
    """Where segments are split at joins the profile still obeys v^2 |kappa| <= a_lat and |ax| <= a, closing too."""
    n = 388
    h = STADIUM_LENGTH_M / n
    m = line_metrics(stadium_xy((np.arange(n) + 0.9) * h), h, True, vehicle(a_mps2=4.0, v_max_mps=30.0), 30.0)
    assert np.all(m.v_mps**2 * np.abs(m.kappa_radpm) <= 4.0 + 1e-6)
    assert np.all(np.abs(m.ax_mps2) <= 4.0 + 1e-6)
    assert abs(m.v_mps[0] ** 2 - m.v_mps[-1] ** 2) / (2 * m.ds_m[-1]) <= 4.0 + 1e-6
    assert m.lap_time_s == pytest.approx(lap_time_s(m.v_mps, m.ds_m, True))


def _straight_then_arc(kink_deg: float, phase: float) -> tuple[np.ndarray, np.ndarray]:
    """Open line: 40 m straight along +x to the origin, then a left arc r = 30 m, leaving at ``kink_deg``."""
    s = np.arange(-40.0, 40.0, 1.0) + phase
    th0 = math.radians(kink_deg)
    on_arc = s > 0
    th = th0 + np.where(on_arc, s, 0.0) / 30
    x = np.where(on_arc, 30 * (np.sin(th) - math.sin(th0)), s)
    y = np.where(on_arc, 30 * (math.cos(th0) - np.cos(th)), 0.0)
    return np.column_stack([x, y]), s


def test_jump_found_kink_is_not():
    xy, s = _straight_then_arc(0.0, 0.4)
    jumps = curvature_jumps(xy, False)
    assert len(jumps.seg) == 1
    i = int(jumps.seg[0])
    assert s[i] < 0 < s[i + 1]
    assert jumps.frac[0] == pytest.approx(0.6, abs=2e-3)
    assert jumps.kappa_left_radpm[0] == pytest.approx(0.0, abs=1e-9)
    assert jumps.kappa_right_radpm[0] == pytest.approx(1 / 30, rel=1e-9)
    kappa, split = _node_kappa(xy, 1.0, False)
    assert kappa[1:-1] == pytest.approx(np.where(s > 0, 1 / 30, 0.0)[1:-1], abs=1e-9)
    assert split[i] == pytest.approx(0.6, abs=2e-3)
    # a 10 degree corner where the arc starts: a kink, its turn has to stay in the curvature
    xy, s = _straight_then_arc(10.0, 0.4)
    assert len(curvature_jumps(xy, False).seg) == 0
    kappa, split = _node_kappa(xy, 1.0, False)
    assert np.all(split == 0.5)
    assert kappa.max() > 2 / 30


def test_open_line_ends():
    th = np.linspace(0, 1.5, 40)
    xy = 20.0 * np.column_stack([np.cos(th), np.sin(th)])
    m = line_metrics(xy, 20.0 * 1.5 / 39, False, vehicle(), 20.0)
    assert m.kappa_radpm == pytest.approx(np.full(40, 1 / 20), rel=1e-9)  # the natural spline alone: 0 at the ends
    assert len(m.ds_m) == len(m.ax_mps2) - 1 == 39
    assert math.isfinite(m.lap_time_s)


def test_refine_at_jumps_adds_points_on_the_stadium_only_at_jumps():
    s = np.arange(0.0, STADIUM_LENGTH_M - 1e-9, 2.0) + 0.7
    xy = stadium_xy(s)
    fine, at = refine_at_jumps(xy, True)
    assert len(fine) == len(xy) + 4 * 3 * JUMP_REFINE_POINTS  # per join: the segment holding it and one either side
    assert np.all(np.diff(at) > 0)
    assert _to_stadium_m(fine).max() < 1e-6
    assert fine[np.isin(at, np.arange(len(xy)))] == pytest.approx(xy)
    th = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = 30.0 * np.column_stack([np.cos(th), np.sin(th)])
    same, at = refine_at_jumps(circle, True)
    assert same is circle or np.array_equal(same, circle)
    assert np.array_equal(at, np.arange(200))
