"""Centre line preprocessing: checks, smoothing spline, even resampling at ``step_m``.

Frame: local ENU metres (x east, y north). Normals point left of the driving
direction. The smoothing spline is parametrised by chord length of the input;
the resampled nodes are evenly spaced in arc length of that spline. A clean
input (interpolated, not smoothed) gets points on the circles either side of
each jump in its curvature first (:func:`refine_at_jumps`), so the spline does
not ring there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.polyline import loop, pairs_within, segment_lengths, unit_tangents
from av4ev_cli.raceline.spline import curvature_jumps, fit_param_spline
from av4ev_cli.track import Track

MIN_INPUT_POINTS = 10  # fewer than this cannot describe a track
MAX_GAP_RATIO = 8.0  # a gap this many times the median spacing makes the line too sparse
MAX_TURN_DEG = 60.0  # heading change between consecutive input segments
MAX_SIGMA_M = 0.10  # at most this much lateral noise (rms, metres) is smoothed away
NOISE_FLOOR_M = 0.005  # below this the centre line is interpolated, not smoothed
MIN_NODES = 20  # resampled nodes at least
MIN_LOOP_M = 50.0  # a self-crossing that closes a shorter loop is a fault (glitch, reversed points)
MIN_CROSS_DEG = 20.0  # so is one at a shallower angle (the line runs back over itself)
JUMP_REFINE_POINTS = 8  # points added in each input segment at and next to a jump in curvature
JUMP_MEET_TOL = 0.01  # the circles either side of a jump must meet within this fraction of its segment


@dataclass(frozen=True)
class Reference:
    """Evenly resampled, smoothed centre line with widths (N nodes, ``step_m`` apart)."""

    xy_m: np.ndarray  # (N, 2) centre line nodes
    normals: np.ndarray  # (N, 2) unit left normals
    w_right_m: np.ndarray  # (N,) distance to the right edge along the normal
    w_left_m: np.ndarray  # (N,)
    s_m: np.ndarray  # (N,) arc length of the nodes
    step_m: float  # node spacing (arc length); also the spline parameter step
    length_m: float  # whole length (closed: including the closing segment)
    closed: bool


def default_step_m(length_m: float) -> float:
    """Default node spacing: ~1 m on a kart track, up to 3 m on a long circuit (0.25 m steps)."""
    return float(min(3.0, max(0.5, round(length_m / 400.0 * 4) / 4)))


def noise_sigma_m(xy_m: np.ndarray, closed: bool) -> float:
    """Robust estimate of the lateral noise (rms, m) of a centre line from its 4th differences.

    For a smooth curve sampled at spacing ``d`` the 4th difference is O(d^4 kappa'');
    white lateral noise of rms sigma gives a 4th difference of rms sigma*sqrt(70).
    Only the part along the local normal counts, so uneven spacing does not.
    """
    xy = np.vstack([xy_m[-2:], xy_m, xy_m[:2]]) if closed else xy_m
    d4 = xy[:-4] - 4 * xy[1:-3] + 6 * xy[2:-2] - 4 * xy[3:-1] + xy[4:]
    t = unit_tangents(xy, False)[2:-2]
    lateral = np.abs(d4[:, 0] * -t[:, 1] + d4[:, 1] * t[:, 0])
    return float(min(MAX_SIGMA_M, 1.4826 * np.median(lateral) / math.sqrt(70.0)))


def _where_s(s_m: float) -> str:
    return f"s = {s_m:.1f} m"


def check_input(track: Track) -> None:
    """Too few points, big gaps or sharp kinks in the input centre line."""
    xy = track.xy_m
    where = str(track.path) if track.path else track.name
    if len(xy) < MIN_INPUT_POINTS:
        raise InputError(f"centre line too sparse: {len(xy)} points, a race line needs at least "
                         f"{MIN_INPUT_POINTS}", where)
    seg = np.diff(loop(xy, track.closed), axis=0)
    d = np.hypot(seg[:, 0], seg[:, 1])
    s = np.concatenate([[0.0], np.cumsum(d)])
    med = float(np.median(d))
    big = np.flatnonzero(d > MAX_GAP_RATIO * med)
    if big.size:
        i = int(big[np.argmax(d[big])])
        raise InputError(f"centre line too sparse: a {d[i]:.1f} m gap at {_where_s(s[i])} "
                         f"(median spacing {med:.2f} m, at most {MAX_GAP_RATIO:g} times that allowed)", where)
    hd = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs(np.angle(np.exp(1j * (np.roll(hd, -1) - hd))))
    if not track.closed:
        turn = turn[:-1]
    sharp = np.flatnonzero(turn > math.radians(MAX_TURN_DEG))
    if sharp.size:
        i = int(sharp[0])
        raise InputError(f"centre line turns {math.degrees(turn[i]):.0f} deg between two points at "
                         f"{_where_s(s[i + 1])}: too sparse or a spike there (at most {MAX_TURN_DEG:g} deg)", where)


def _segments_cross(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Proper crossing of segments a0-a1 and b0-b1 (vectorised, rows)."""

    def orient(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    o1, o2 = orient(a0, a1, b0), orient(a0, a1, b1)
    o3, o4 = orient(b0, b1, a0), orient(b0, b1, a1)
    return (o1 * o2 < 0) & (o3 * o4 < 0)


def _crossings(xy_m: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segments (start a, end b, length) of a polyline and the index pairs (i < j) of those that cross."""
    pts = loop(xy_m, closed)
    a, b = pts[:-1], pts[1:]
    seg = np.hypot(*(b - a).T)
    none = np.zeros(0, dtype=int)
    pairs = pairs_within(0.5 * (a + b), float(seg.max()) + 1e-9)
    if len(pairs) == 0:
        return a, b, seg, none, none
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.abs(i - j)
    keep = (gap > 1) & ~(closed & (gap == len(a) - 1))  # neighbours share a point, they do not cross
    i, j = i[keep], j[keep]
    hit = _segments_cross(a[i], b[i], a[j], b[j])
    return a, b, seg, np.minimum(i[hit], j[hit]), np.maximum(i[hit], j[hit])


def self_crossing(xy_m: np.ndarray, closed: bool) -> tuple[int, int] | None:
    """Indices (i, j) of two segments that cross in a way no track does, or None. O(N log N).

    A crossing is a fault when the loop it closes is short (under ``MIN_LOOP_M``)
    or the two segments meet at a shallow angle (under ``MIN_CROSS_DEG``). A
    figure-of-eight (Suzuka's bridge) crosses far along the lap at a steep
    angle and is allowed.
    """
    a, b, seg, i, j = _crossings(xy_m, closed)
    if i.size == 0:
        return None
    s = np.concatenate([[0.0], np.cumsum(seg)])
    loop_m = s[j] - s[i + 1]
    if closed:
        loop_m = np.minimum(loop_m, s[-1] - loop_m)
    ta, tb = b[i] - a[i], b[j] - a[j]
    cosang = np.abs(np.einsum("ij,ij->i", ta, tb)) / (seg[i] * seg[j])
    bad = (loop_m < MIN_LOOP_M) | (cosang > math.cos(math.radians(MIN_CROSS_DEG)))
    if not bad.any():
        return None
    k = int(np.flatnonzero(bad)[0])
    return int(i[k]), int(j[k])


def crosses_itself(xy_m: np.ndarray, closed: bool) -> bool:
    """True if the line crosses itself anywhere (a figure-of-eight included)."""
    return bool(_crossings(xy_m, closed)[3].size)


def _arc_points(p0_m: np.ndarray, yaw0_rad: np.ndarray, kappa_radpm: np.ndarray, s_m: np.ndarray) -> np.ndarray:
    """Points (J, K, 2) at arc lengths ``s_m`` (J, K; negative: backwards) along circles from ``p0_m`` (J, 2)."""
    half = kappa_radpm[:, None] * s_m / 2
    chord = s_m * np.sinc(half / np.pi)
    ang = yaw0_rad[:, None] + half
    return p0_m[:, None, :] + np.stack([chord * np.cos(ang), chord * np.sin(ang)], axis=-1)


def _arc_length_m(chord_m: np.ndarray, kappa_radpm: np.ndarray) -> np.ndarray:
    """Arc length of a circle of curvature ``kappa`` over a chord."""
    x = np.clip(np.abs(kappa_radpm) * chord_m / 2, 0.0, 1.0)
    return chord_m / np.sinc(np.arcsin(x) / np.pi)


def refine_at_jumps(xy_m: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Input points plus points on the one-sided circles around each jump in curvature.

    An interpolating cubic spline rings where the curvature of the points it
    goes through jumps (a straight meeting an arc), and nodes resampled between
    input points inherit it. At each jump (:func:`.spline.curvature_jumps`)
    ``JUMP_REFINE_POINTS`` points are added in the segment that holds it (on the
    circle before up to where the turn puts the jump, on the circle after from
    there) and in the segment on either side (on that side's circle), so the
    ringing dies within the added points. Returns the points (M, 2) and the
    fractional index of each in the input (for the widths).
    """
    xy = np.asarray(xy_m, dtype=float)
    n = len(xy)
    at = np.arange(n, dtype=float)
    jumps = curvature_jumps(xy, closed)
    if jumps.seg.size == 0:
        return xy, at
    ds = segment_lengths(xy, closed)
    k = jumps.seg
    t = np.arange(1, JUMP_REFINE_POINTS + 1) / (JUMP_REFINE_POINTS + 1)
    kl, kr = jumps.kappa_left_radpm, jumps.kappa_right_radpm
    # the segment with the jump: on the circle before from node k, on the circle after back from node k+1
    p0, p1 = xy[k], xy[(k + 1) % n]
    before = _arc_points(p0, jumps.yaw_left_rad, kl, ds[k][:, None] * t)
    after = _arc_points(p1, jumps.yaw_right_rad, kr, -ds[k][:, None] * (1 - t))
    mid = np.where((t <= jumps.frac[:, None])[..., None], before, after)
    # the two circles must meet where the turn puts the jump (a kink or a wiggle does not)
    meet_before = _arc_points(p0, jumps.yaw_left_rad, kl, (ds[k] * jumps.frac)[:, None])[:, 0]
    meet_after = _arc_points(p1, jumps.yaw_right_rad, kr, -(ds[k] * (1 - jumps.frac))[:, None])[:, 0]
    fits = np.hypot(*(meet_before - meet_after).T) <= JUMP_MEET_TOL * ds[k]
    # the segments on either side lie on the circle of their side
    prev_seg = (k - 1) % len(ds)
    next_seg = (k + 1) % len(ds)
    left = _arc_points(p0, jumps.yaw_left_rad, kl, -_arc_length_m(ds[prev_seg], kl)[:, None] * (1 - t))
    right = _arc_points(p1, jumps.yaw_right_rad, kr, _arc_length_m(ds[next_seg], kr)[:, None] * t)
    segs = np.concatenate([k[fits], prev_seg[fits], next_seg[fits]])
    new = np.concatenate([mid[fits], left[fits], right[fits]])
    segs, first = np.unique(segs, return_index=True)  # a segment next to two jumps: the first claim
    new = new[first]
    xy_all = np.vstack([xy, new.reshape(-1, 2)])
    at_all = np.concatenate([at, (segs[:, None] + t).ravel()])
    order = np.argsort(at_all, kind="stable")
    return xy_all[order], at_all[order]


def prepare(track: Track, step_m: float) -> Reference:
    """Smooth and resample ``track``'s centre line and widths at ``step_m``.

    InputError if the centre line is too sparse, kinked or crosses itself.
    """
    check_input(track)
    where = str(track.path) if track.path else track.name
    xy = track.xy_m
    closed = track.closed
    cross = self_crossing(xy, closed)
    if cross is not None:
        s = track.s_m
        raise InputError(f"centre line crosses itself (segments at {_where_s(s[cross[0]])} and "
                         f"{_where_s(s[cross[1]])})", where)
    sigma = noise_sigma_m(xy, closed)
    sigma = 0.0 if sigma < NOISE_FLOOR_M else sigma
    # interpolated (not smoothed): no ringing from jumps in curvature (a straight meeting an arc)
    xy_fit, at_input = refine_at_jumps(xy, closed) if sigma == 0.0 else (xy, np.arange(len(xy), dtype=float))
    pts = loop(xy_fit, closed)
    at_input = np.append(at_input, len(xy)) if closed else at_input
    d = np.hypot(*np.diff(pts, axis=0).T)
    u = np.concatenate([[0.0], np.cumsum(d)])
    m = len(pts)
    fit = fit_param_spline(u, pts, closed, s=m * sigma**2)
    # arc length of the smoothing spline on a fine grid, then even nodes in arc length
    uf = np.linspace(u[0], u[-1], 10 * m + 1)
    fx, fy = fit(uf).T
    sf = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(fx), np.diff(fy)))])
    length = float(sf[-1])
    n = max(MIN_NODES, int(round(length / step_m)))
    if closed:
        s_nodes = np.arange(n) * (length / n)
        h = length / n
    else:
        n += 1
        s_nodes = np.linspace(0.0, length, n)
        h = length / (n - 1)
    u_nodes = np.interp(s_nodes, sf, uf)
    x, y = fit(u_nodes).T
    dx, dy = fit(u_nodes, der=1).T
    nrm = np.hypot(dx, dy)
    normals = np.column_stack([-dy / nrm, dx / nrm])
    wr_in = np.append(track.w_right_m, track.w_right_m[0]) if closed else track.w_right_m
    wl_in = np.append(track.w_left_m, track.w_left_m[0]) if closed else track.w_left_m
    k_nodes = np.interp(u_nodes, u, at_input)  # fractional input index: widths along the input
    wr = np.interp(k_nodes, np.arange(len(wr_in)), wr_in)
    wl = np.interp(k_nodes, np.arange(len(wl_in)), wl_in)
    nodes = np.column_stack([x, y])
    cross = self_crossing(nodes, closed)
    if cross is not None:
        raise InputError(f"smoothed centre line crosses itself near {_where_s(s_nodes[cross[0]])} and "
                         f"{_where_s(s_nodes[cross[1]])}", where)
    return Reference(nodes, normals, wr, wl, s_nodes, float(h), length, closed)


def alpha_bounds(ref: Reference, half_width_m: float, margin_m: float, where: str | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Lateral offset bounds (metres, + left) keeping ``half_width_m + margin_m`` off each edge.

    InputError naming the arc length where the track is too narrow.
    """
    keep = half_width_m + margin_m
    lo = -ref.w_right_m + keep
    hi = ref.w_left_m - keep
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        width = ref.w_right_m + ref.w_left_m
        i = int(bad[np.argmin(width[bad])])
        first, last = ref.s_m[bad[0]], ref.s_m[bad[-1]]
        span = _where_s(first) if bad.size == 1 else f"{bad.size} places between s = {first:.1f} and {last:.1f} m"
        raise InputError(
            f"track too narrow at {span}: {width[i]:.2f} m wide at {_where_s(ref.s_m[i])}, the vehicle needs "
            f"{2 * keep:.2f} m (width {2 * half_width_m:.2f} m + 2 x margin {margin_m:.2f} m)", where)
    return lo, hi


def tighten_bounds(ref: Reference, lo: np.ndarray, hi: np.ndarray, d_left, d_right, keep_m: float,
                   where: str | None = None, rounds: int = 8, frac: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Shrink the offset bounds until the extreme points keep ``keep_m`` from both edge polylines.

    Offsets along the normal are not distances: where a corner is tighter than
    the track is wide, the inner edge folds and a point ``w - keep`` along the
    normal can be closer than ``keep`` to another part of that edge.
    ``d_left``/``d_right`` (:class:`~av4ev_cli.polyline.EdgeDistance`) map points (K, 2) and their lap
    fractions ``frac`` (None: whole edge) to their distance from each edge.
    """
    lo, hi = lo.copy(), hi.copy()
    for _ in range(rounds):
        changed = False
        for bound, sign in ((hi, -1.0), (lo, 1.0)):
            pts = ref.xy_m + ref.normals * bound[:, None]
            cap = keep_m + 1.0  # only points closer than keep_m matter
            d = np.minimum(d_left(pts, frac, cap_m=cap), d_right(pts, frac, cap_m=cap))
            short = d < keep_m - 1e-4
            if short.any():
                bound[short] += sign * (keep_m - d[short] + 2e-3)
                changed = True
        if not changed:
            break
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"track too narrow at {_where_s(ref.s_m[i])}: no point there keeps {keep_m:.2f} m "
                         "from both edges (half the vehicle width + margin)", where)
    return lo, hi
