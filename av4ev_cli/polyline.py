"""Polyline geometry in the local frame (metres), vectorised with numpy.

Polylines are (N, 2) arrays; ``closed`` means the last point joins the first.
Left normal = unit tangent rotated +90 degrees.
"""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np


def loop(a: np.ndarray, closed: bool) -> np.ndarray:
    """``a`` (points or per-point values) with its first row repeated at the end when closed."""
    return np.concatenate([a, a[:1]]) if closed else a


def segment_lengths(xy: np.ndarray, closed: bool) -> np.ndarray:
    """Length (m) of each segment: N values when closed (the last one closes the loop), else N - 1."""
    return np.hypot(*np.diff(loop(xy, closed), axis=0).T)


def unit_tangents(xy: np.ndarray, closed: bool) -> np.ndarray:
    """Unit tangents of a polyline by central differences (one-sided at open ends)."""
    d = np.roll(xy, -1, axis=0) - np.roll(xy, 1, axis=0) if closed else np.gradient(xy, axis=0)
    n = np.hypot(d[:, 0], d[:, 1])
    n[n == 0] = 1.0
    return d / n[:, None]


def left_normals(xy: np.ndarray, closed: bool) -> np.ndarray:
    """Unit normals pointing left of the direction of travel (tangent rotated +90 degrees), (N, 2)."""
    t = unit_tangents(xy, closed)
    return np.column_stack([-t[:, 1], t[:, 0]])


def signed_area(xy: np.ndarray) -> float:
    """Shoelace area of a closed polygon; > 0 when counter-clockwise."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def points_in_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule point-in-polygon, vectorised over points."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x1, y1 = poly[:, 0][None, :], poly[:, 1][None, :]
    x2, y2 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    crosses = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
    return (crosses & (x < xint)).sum(axis=1) % 2 == 1


def resample_polyline(xy: np.ndarray, step_m: float, closed: bool) -> np.ndarray:
    """Evenly spaced points along a polyline (linear), about ``step_m`` apart."""
    pts = loop(xy, closed)
    s = np.concatenate([[0.0], np.cumsum(segment_lengths(xy, closed))])
    n = max(int(round(s[-1] / step_m)), 3)
    t = np.linspace(0.0, s[-1], n, endpoint=not closed)
    return np.column_stack([np.interp(t, s, pts[:, 0]), np.interp(t, s, pts[:, 1])])


def moving_average(xy: np.ndarray, window: int, closed: bool) -> np.ndarray:
    """Moving average over ``window`` points (periodic if closed, shrinking at open ends)."""
    if window < 2:
        return xy
    k = np.ones(window) / window
    if closed:
        pad = window
        ext = np.vstack([xy[-pad:], xy, xy[:pad]])
        out = np.column_stack([np.convolve(ext[:, i], k, mode="same") for i in range(2)])
        return out[pad:-pad]
    half = window // 2
    cs = np.vstack([np.zeros((1, 2)), np.cumsum(xy, axis=0)])
    idx = np.arange(len(xy))
    lo, hi = np.maximum(idx - half, 0), np.minimum(idx + half + 1, len(xy))
    out = (cs[hi] - cs[lo]) / (hi - lo)[:, None]
    out[0], out[-1] = xy[0], xy[-1]
    return out


def ray_distances(origins: np.ndarray, dirs: np.ndarray, poly: np.ndarray, closed: bool) -> np.ndarray:
    """Distance along each ray (origin + t*dir, t > 0) to the nearest crossing of a polyline.

    NaN where a ray misses. Vectorised in chunks over rays x segments.
    """
    a = poly
    b = np.roll(poly, -1, axis=0) if closed else poly[1:]
    a = a if closed else poly[:-1]
    d = b - a
    out = np.full(len(origins), np.nan)
    chunk = max(1, 2_000_000 // max(len(a), 1))
    for lo in range(0, len(origins), chunk):
        p = origins[lo : lo + chunk, None, :]
        n = dirs[lo : lo + chunk, None, :]
        ap = a[None, :, :] - p
        denom = n[..., 0] * d[None, :, 1] - n[..., 1] * d[None, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ap[..., 0] * d[None, :, 1] - ap[..., 1] * d[None, :, 0]) / denom
            u = (ap[..., 0] * n[..., 1] - ap[..., 1] * n[..., 0]) / denom
        ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf)
        best = t.min(axis=1)
        best[~np.isfinite(best)] = np.nan
        out[lo : lo + chunk] = best
    return out


def _densify(poly: np.ndarray, closed: bool, max_seg_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Polyline with segments of at most ``max_seg_m`` (same shape), and the lap fraction of each vertex."""
    pts = loop(poly, closed)
    seg = np.diff(pts, axis=0)
    k = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / max_seg_m).astype(int))
    idx = np.repeat(np.arange(len(seg)), k)
    start = np.repeat(np.cumsum(k) - k, k)
    frac = (np.arange(len(idx)) - start) / np.repeat(k, k)  # position within each segment
    out = pts[idx] + seg[idx] * frac[:, None]
    out = out if closed else np.vstack([out, pts[-1:]])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(out, axis=0).T))])
    total = cum[-1] + (np.hypot(*(out[0] - out[-1])) if closed else 0.0)
    return out, (cum / total if total > 0 else np.zeros_like(cum))  # a polyline of one point: no fraction


class PointGrid:
    """Points (M, 2) bucketed in square cells of ``cell_m`` (sorted by cell), for neighbour searches.

    numpy only: a sorted array of cell keys and ``searchsorted``, no tree.
    """

    def __init__(self, pts_m: np.ndarray, cell_m: float) -> None:
        self.pts = np.asarray(pts_m, dtype=float)
        self.cell = float(cell_m)
        self.low = self.pts.min(axis=0)
        ij = np.floor((self.pts - self.low) / self.cell).astype(np.int64)
        self.size = ij.max(axis=0) + 1  # cells along x and y
        key = ij[:, 0] * self.size[1] + ij[:, 1]
        self.index = np.argsort(key, kind="stable")
        self.keys = key[self.index]

    def block(self, q_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All (query, point) index pairs with the point in the 3 x 3 cells around the query's cell.

        Every point within ``cell_m`` of a query is among them.
        """
        qij = np.floor((np.asarray(q_m, dtype=float) - self.low) / self.cell).astype(np.int64)
        los, his = [], []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                ix, iy = qij[:, 0] + dx, qij[:, 1] + dy
                inside = (ix >= 0) & (ix < self.size[0]) & (iy >= 0) & (iy < self.size[1])
                key = np.where(inside, ix * self.size[1] + iy, -1)
                lo = np.searchsorted(self.keys, key, side="left")
                hi = np.where(inside, np.searchsorted(self.keys, key, side="right"), lo)
                los.append(lo)
                his.append(hi)
        lo, hi = np.stack(los, axis=1).ravel(), np.stack(his, axis=1).ravel()
        counts = hi - lo
        q = np.repeat(np.arange(len(qij)).repeat(9), counts)
        start = np.repeat(np.cumsum(counts) - counts, counts)
        pos = np.repeat(lo, counts) + (np.arange(int(counts.sum())) - start)
        return q, self.index[pos]

    def pairs_within(self, radius_m: float) -> np.ndarray:
        """Index pairs (K, 2), i < j, of the points at most ``radius_m`` apart (the grid's cell >= radius),
        sorted."""
        i, j = self.block(self.pts)
        keep = i < j
        i, j = i[keep], j[keep]
        d = self.pts[i] - self.pts[j]
        near = np.einsum("ij,ij->i", d, d) <= radius_m * radius_m
        pairs = np.column_stack([i[near], j[near]])
        return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def pairs_within(pts_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Index pairs (K, 2), i < j, sorted, of the points (M, 2) at most ``radius_m`` apart. O(M) for an even line."""
    pts = np.asarray(pts_m, dtype=float)
    if len(pts) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    return PointGrid(pts, max(float(radius_m), 1e-9)).pairs_within(radius_m)


class EdgeDistance:
    """Exact distance (m) from points to one polyline, built once for many queries (numpy only).

    The polyline is divided into segments of at most ``max_seg_m`` (same shape) bucketed by
    their midpoints in grids of doubling cell size. A query's nearest segment is settled in
    the first grid where it lies within one cell less half a segment (every segment that
    comes closer has its midpoint in the 3 x 3 block around the query); queries beyond every
    grid are searched against all segments.
    """

    CHUNK = 4096  # queries at a time (bounds the candidate arrays)

    def __init__(self, poly_m: np.ndarray, closed: bool, max_seg_m: float = 1.0) -> None:
        pts, frac = _densify(np.asarray(poly_m, float), closed, max_seg_m)
        self.closed = closed
        self.a = pts if closed else pts[:-1]
        self.ab = (np.roll(pts, -1, axis=0) if closed else pts[1:]) - self.a
        df = (np.roll(frac, -1) - frac) % 1.0 if closed else np.diff(frac)
        self.frac = (frac[: len(self.a)] + 0.5 * df) % 1.0 if closed else frac[:-1] + 0.5 * df  # of each midpoint
        self.half = 0.5 * float(np.hypot(self.ab[:, 0], self.ab[:, 1]).max())
        mid = self.a + 0.5 * self.ab
        extent = float(np.ptp(mid, axis=0).max())
        cell = max(4.0 * max_seg_m, 4.0 * self.half)
        self.grids = [PointGrid(mid, cell)]
        while cell <= extent:
            cell *= 2.0
            self.grids.append(PointGrid(mid, cell))

    def _dist(self, q_m: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """Distance from points ``q_m`` (K, 2) to segments ``seg`` (K,)."""
        a, ab = self.a[seg], self.ab[seg]
        t = np.einsum("ij,ij->i", q_m - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
        foot = a + ab * np.clip(t, 0.0, 1.0)[:, None]
        return np.hypot(*(foot - q_m).T)

    def _accept(self, qfrac: np.ndarray | None, qi: np.ndarray, seg: np.ndarray, window: float) -> np.ndarray:
        if qfrac is None:
            return np.ones(len(qi), dtype=bool)
        df = np.abs(self.frac[seg] - qfrac[qi])
        return (np.minimum(df, 1.0 - df) if self.closed else df) <= window

    def _block_min(self, grid: PointGrid, q_m: np.ndarray, qfrac: np.ndarray | None, window: float) -> np.ndarray:
        """Smallest distance to an accepted segment with its midpoint in the 3 x 3 block (inf if none)."""
        qi, seg = grid.block(q_m)
        ok = self._accept(qfrac, qi, seg, window)
        qi, seg = qi[ok], seg[ok]
        out = np.full(len(q_m), np.inf)
        if qi.size:
            counts = np.bincount(qi, minlength=len(q_m))  # candidates come grouped by query, in order
            has = counts > 0
            out[has] = np.minimum.reduceat(self._dist(q_m[qi], seg), (np.cumsum(counts) - counts)[has])
        return out

    def _nearest(self, q_m: np.ndarray, qfrac: np.ndarray | None, window: float, cap_m: float) -> np.ndarray:
        best = np.full(len(q_m), np.inf)
        todo = np.arange(len(q_m))
        bound = np.zeros(len(q_m))  # an accepted segment is this close: smaller grids cannot settle it
        for grid in self.grids:
            now = todo[bound[todo] <= grid.cell]
            if now.size == 0:
                continue
            d = np.concatenate([self._block_min(grid, q_m[now[lo : lo + self.CHUNK]],
                                                None if qfrac is None else qfrac[now[lo : lo + self.CHUNK]], window)
                                for lo in range(0, now.size, self.CHUNK)])
            done = d <= grid.cell - self.half
            best[now[done]] = d[done]
            if grid.cell - self.half >= cap_m:  # farther than the cap: only "at least this far" is needed
                best[now[~done]] = grid.cell - self.half
                done[:] = True
            bound[now] = np.where(np.isfinite(d), d + self.half, bound[now])
            todo = np.setdiff1d(todo, now[done], assume_unique=True)
            if todo.size == 0:
                return best
        all_seg = np.arange(len(self.a))
        for i in todo:  # far outside every grid: all segments
            qi = np.full(len(all_seg), i)
            ok = self._accept(qfrac, qi, all_seg, window)
            if ok.any():
                best[i] = float(self._dist(np.repeat(q_m[i : i + 1], int(ok.sum()), axis=0), all_seg[ok]).min())
        return best

    def __call__(self, points_m: np.ndarray, frac: np.ndarray | None = None, window: float = 0.125,
                 cap_m: float = np.inf) -> np.ndarray:
        """Distances; with ``frac`` (lap fraction of each point) only edge parts within ``window`` of it
        count, so the other branch of a figure-of-eight is not an edge. Distances of ``cap_m`` or more
        may come back as any value >= ``cap_m`` (a cheaper search, when only near points matter)."""
        points_m = np.asarray(points_m, float)
        if frac is None:
            return self._nearest(points_m, None, window, cap_m)
        d = self._nearest(points_m, np.asarray(frac, float), window, cap_m)
        off = ~np.isfinite(d)  # no part of the edge on this branch at all: the whole edge
        if off.any():
            d[off] = self._nearest(points_m[off], None, window, cap_m)
        return d

    @cached_property
    def _columns(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Segment starts and directions as contiguous columns, and squared lengths (for :meth:`one`)."""
        ab2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        return (np.ascontiguousarray(self.a[:, 0]), np.ascontiguousarray(self.a[:, 1]),
                np.ascontiguousarray(self.ab[:, 0]), np.ascontiguousarray(self.ab[:, 1]), ab2)

    def one(self, x_m: float, y_m: float) -> float:
        """Exact distance (m) from one point, against every segment at once: for a single query on
        a line of a few thousand segments this is cheaper than the grids (no ``frac`` window)."""
        ax, ay, bx, by, ab2 = self._columns
        px, py = x_m - ax, y_m - ay
        u = np.clip((px * bx + py * by) / ab2, 0.0, 1.0)
        dx, dy = px - u * bx, py - u * by
        return math.sqrt(float(np.min(dx * dx + dy * dy)))


def distance_to_polyline(points_m: np.ndarray, poly_m: np.ndarray, closed: bool) -> np.ndarray:
    """Distance (m) from each point to a polyline (see :class:`EdgeDistance`)."""
    return EdgeDistance(poly_m, closed)(points_m)
