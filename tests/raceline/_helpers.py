"""Helpers for the race-line tests: synthetic tracks and an independent boundary check."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path as MplPath

from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle


def vehicle(width_m: float = 1.0, a_mps2: float = 5.0, v_max_mps: float = 20.0) -> Vehicle:
    return Vehicle(name="test", wheelbase_m=1.0, track_width_m=min(1.0, width_m), width_m=width_m, length_m=2.0,
                   mass_kg=100.0, max_steer_shaft_deg=30.0, max_speed_mps=v_max_mps, max_accel_mps2=a_mps2,
                   max_decel_mps2=a_mps2, max_lat_accel_mps2=a_mps2)


def circle_track(radius_m: float, half_width_m: float, n: int = 400) -> Track:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.column_stack([radius_m * np.cos(th), radius_m * np.sin(th)])  # counter-clockwise: left = inside
    return Track("circle", xy, np.full(n, half_width_m), np.full(n, half_width_m), True)


def stadium_xy(s_m: np.ndarray, straight_m: float = 100.0, radius_m: float = 30.0) -> np.ndarray:
    """Points of a stadium (counter-clockwise, start at the bottom straight) at arc lengths s."""
    arc = np.pi * radius_m
    half = straight_m + arc
    q, r = np.divmod(np.asarray(s_m, float), half)
    sign = np.where(q % 2 == 0, 1.0, -1.0)
    on_straight = r < straight_m
    xs = np.where(on_straight, r, straight_m)
    th = (r - straight_m) / radius_m - np.pi / 2
    x = np.where(on_straight, xs, straight_m + radius_m * np.cos(th))
    y = np.where(on_straight, -radius_m, radius_m * np.sin(th))
    # second half: mirror through the centre of the stadium
    cx = straight_m / 2
    return np.column_stack([cx + sign * (x - cx), sign * y])


def segment_distances(points: np.ndarray, poly: np.ndarray, closed: bool, frac: np.ndarray | None = None
                      ) -> np.ndarray:
    """Brute force: distance from every point to every segment of a polyline, minimum per point.

    With ``frac`` (lap fraction of each point) segments more than 1/8 lap away are left out
    (the other branch of a figure-of-eight)."""
    pts = np.vstack([poly, poly[:1]]) if closed else poly
    a, b = pts[:-1], pts[1:]
    ab = b - a
    seg_len = np.hypot(*ab.T)
    seg_frac = (np.cumsum(seg_len) - seg_len / 2) / seg_len.sum()
    out = np.empty(len(points))
    for k in range(0, len(points), 256):  # chunks keep memory small
        p = points[k:k + 256, None, :]
        t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0, 1)
        d = np.hypot(*np.moveaxis(a + ab * t[..., None] - p, -1, 0))
        if frac is not None:
            df = np.abs(seg_frac[None, :] - frac[k:k + 256, None])
            d = np.where(np.minimum(df, 1 - df) <= 0.125, d, np.inf)
        out[k:k + 256] = d.min(axis=1)
    return out


def check_inside(track: Track, xy: np.ndarray, half_width_m: float, tol_m: float, figure_eight: bool = False
                 ) -> float:
    """Assert every point lies between the edges with the vehicle's half width clear; return min clearance."""
    left = track.left_m if track.left_m is not None else track.left_edge_m
    right = track.right_m if track.right_m is not None else track.right_edge_m
    frac = None
    if figure_eight:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        frac = s / (s[-1] + np.hypot(*(xy[0] - xy[-1])))
    d = np.minimum(segment_distances(xy, left, track.closed, frac), segment_distances(xy, right, track.closed, frac))
    assert d.min() >= half_width_m - tol_m, f"vehicle crosses an edge: clearance {d.min() - half_width_m:.3f} m"
    if track.closed and not figure_eight:  # inside the area between the two closed edges
        inside_l = MplPath(left).contains_points(xy)
        inside_r = MplPath(right).contains_points(xy)
        assert np.all(inside_l != inside_r), "race line point outside the track area"
    return float(d.min() - half_width_m)
