"""Velocity profile along a path: forward-backward passes under a combined acceleration limit.

Limits come from the vehicle: a friction circle with constant ``max_accel``,
``max_decel`` and ``max_lat_accel``, or the g-g-v table when the file has one
(linear in speed). Along segment ``i`` (node ``i`` to ``i+1``, length
``ds_i``) the acceleration is constant, so ``v_(i+1)^2 = v_i^2 + 2 a ds_i``;
the longitudinal limit left over is
``ax_max(v) * sqrt(1 - (v^2 |kappa| / ay_max(v))^2)`` (an ellipse), averaged
over the two ends of the segment (Heun's rule). Speeds are capped by
``sqrt(ay_max / |kappa|)`` and ``v_max``. Where the curvature jumps inside a
segment, ``split`` (from :func:`.spline.node_curvature`) weights the two ends by
the part of the segment each one's curvature covers instead of half and half.

Closed paths start both passes at the node with the lowest cap, which every
feasible profile reaches, so the speed at the end of the lap equals the speed
at its start. Open paths start from rest.

The passes are a sequential recurrence (each speed depends on the previous
one), done in one tight loop over Python floats; everything else is numpy.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable

import numpy as np

from av4ev_cli.vehicle import Vehicle

Limits = Callable[[float], tuple[float, float, float]]  # v -> (ax_max, ax_brake, ay_max)


def _limits_fn(vehicle: Vehicle) -> Limits:
    """Scalar (ax_max, ax_brake, ay_max) at a speed, from the g-g-v table or the constants."""
    if vehicle.ggv is None:
        const = (vehicle.max_accel_mps2, vehicle.max_decel_mps2, vehicle.max_lat_accel_mps2)
        return lambda v: const
    vs = [p.v_mps for p in vehicle.ggv]
    rows = [(p.ax_max_mps2, p.ax_min_mps2, p.ay_max_mps2) for p in vehicle.ggv]

    def fn(v: float) -> tuple[float, float, float]:
        if v <= vs[0]:
            return rows[0]
        if v >= vs[-1]:
            return rows[-1]
        j = bisect.bisect_right(vs, v)
        t = (v - vs[j - 1]) / (vs[j] - vs[j - 1])
        a, b = rows[j - 1], rows[j]
        return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]))

    return fn


def speed_cap_mps(kappa_radpm: np.ndarray, vehicle: Vehicle, v_max_mps: float) -> np.ndarray:
    """Cap ``min(v_max, sqrt(ay_max(v)/|kappa|))`` at each node (fixed point for a g-g-v table)."""
    k = np.maximum(np.abs(kappa_radpm), 1e-12)
    v = np.full_like(k, v_max_mps)
    for _ in range(1 if vehicle.ggv is None else 8):  # ay_max depends on v with a table
        ay = vehicle.accel_limits(v)[2]
        v = np.minimum(v_max_mps, np.sqrt(ay / k))
    return v


def _pass_heun(cap: list[float], kappa: list[float], ds: list[float], w: list[float], v0: float, which: int,
               limits: Limits) -> list[float]:
    """One pass: d(v^2)/ds = 2 a(v, kappa) by Heun's rule, the ellipse evaluated at both segment ends.

    An explicit (start-of-segment) rule loses a whole segment of acceleration
    after every corner, which biases the lap by ~0.5% at a 2 m step; averaging
    both ends gives the expected value when a corner ends somewhere inside it.
    ``w[i]``: weight of the start of segment i (0.5: Heun; the part of the
    segment at the start's curvature where the curvature jumps inside it).
    """
    v = [0.0] * len(cap)
    v[0] = vi = min(v0, cap[0])

    def acc(vel: float, k: float) -> float:
        lim = limits(vel)
        r = vel * vel * k / lim[2]
        return lim[which] * math.sqrt(1.0 - r * r) if r < 1.0 else 0.0

    for i in range(len(cap) - 1):
        c = cap[i + 1]
        a0 = acc(vi, kappa[i])
        u = vi * vi + 2.0 * a0 * ds[i]
        vp = math.sqrt(u) if u < c * c else c
        u = vi * vi + 2.0 * ds[i] * (w[i] * a0 + (1.0 - w[i]) * acc(vp, kappa[i + 1]))
        vi = math.sqrt(u) if u < c * c else c
        v[i + 1] = vi
    return v


def _pass(cap: np.ndarray, kseg: np.ndarray, ds: np.ndarray, w: np.ndarray, v0: float, which: int,
          vehicle: Vehicle) -> np.ndarray:
    return np.asarray(_pass_heun(cap.tolist(), kseg.tolist(), ds.tolist(), w.tolist(), v0, which,
                                 _limits_fn(vehicle)))


def velocity_profile(kappa_radpm: np.ndarray, ds_m: np.ndarray, vehicle: Vehicle, v_max_mps: float,
                     closed: bool, v_start_mps: float = 0.0, split: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Speeds (m/s) at the nodes and the constant acceleration (m/s^2) of each segment.

    ``ds_m[i]`` is the length from node i to i+1; closed paths have N segments
    (the last one closes the loop), open paths N-1. ``split[i]`` (default 0.5
    everywhere): the fraction of segment i at node i's curvature, the rest at
    node i+1's.
    """
    k = np.abs(np.asarray(kappa_radpm, dtype=float))
    ds = np.asarray(ds_m, dtype=float)
    n = len(k)
    w = np.full(len(ds), 0.5) if split is None else np.clip(np.asarray(split, dtype=float), 0.0, 1.0)
    cap = speed_cap_mps(k, vehicle, v_max_mps)
    kseg = k
    if closed:
        i0 = int(np.argmin(cap))
        order = np.r_[np.arange(i0, n), np.arange(0, i0 + 1)]  # once round, back to i0
        seg_order = order[:-1]
        c, ks, dd, ww = cap[order], k[order], ds[seg_order], w[seg_order]
        fwd = _pass(c, ks, dd, ww, c[0], 0, vehicle)
        bwd = _pass(c[::-1], ks[::-1], dd[::-1], 1.0 - ww[::-1], c[0], 1, vehicle)[::-1]
        v_loop = np.minimum(fwd, bwd)
        v = np.empty(n)
        v[seg_order] = v_loop[:-1]
        ax = (np.roll(v, -1) ** 2 - v**2) / (2 * ds)
    else:
        fwd = _pass(cap, kseg, ds, w, v_start_mps, 0, vehicle)
        bwd = _pass(cap[::-1], kseg[::-1], ds[::-1], 1.0 - w[::-1], cap[-1], 1, vehicle)[::-1]
        v = np.minimum(fwd, bwd)
        ax = np.append((v[1:] ** 2 - v[:-1] ** 2) / (2 * ds), 0.0)
    return v, ax


def lap_time_s(v_mps: np.ndarray, ds_m: np.ndarray, closed: bool) -> float:
    """Exact time at constant acceleration per segment: sum of 2 ds / (v_i + v_(i+1))."""
    v = np.asarray(v_mps, dtype=float)
    v_next = np.roll(v, -1) if closed else v[1:]
    v_here = v if closed else v[:-1]
    denom = v_here + v_next
    if np.any(denom <= 0):
        return math.inf
    return float(np.sum(2.0 * np.asarray(ds_m)[: len(denom)] / denom))
