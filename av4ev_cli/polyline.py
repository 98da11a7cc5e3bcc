"""Polyline geometry in the local frame (metres), vectorised with numpy.

Polylines are (N, 2) arrays; ``closed`` means the last point joins the first.
Left normal = unit tangent rotated +90 degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def loop(a: np.ndarray, closed: bool) -> np.ndarray:
    """``a`` (points or per-point values) with its first row repeated at the end when closed."""
    return np.concatenate([a, a[:1]]) if closed else a


def segment_lengths(xy: np.ndarray, closed: bool) -> np.ndarray:
    """Length (m) of each segment: N values when closed (the last one closes the loop), else N - 1."""
    return np.hypot(*np.diff(loop(xy, closed), axis=0).T)


def unit_tangents(xy: np.ndarray, closed: bool) -> np.ndarray:
    """Unit tangents of a polyline by central differences (one-sided at open ends)."""
    if closed:
        d = np.roll(xy, -1, axis=0) - np.roll(xy, 1, axis=0)
    else:
        d = np.gradient(xy, axis=0)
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
    return out, cum / total


class EdgeDistance:
    """Distance (m) from points to one polyline: nearest vertex of a finely divided copy (k-d tree,
    built once), then the exact distance to the two segments beside that vertex."""

    def __init__(self, poly_m: np.ndarray, closed: bool, max_seg_m: float = 0.25) -> None:
        self.fine, self.frac = _densify(np.asarray(poly_m, float), closed, max_seg_m)
        self.closed = closed
        self.tree = cKDTree(self.fine)

    def _on_branch(self, points_m: np.ndarray, frac: np.ndarray, window: float, k: int) -> np.ndarray:
        """Index of the nearest fine vertex within ``window`` lap fraction of each point, -1 if none in the k nearest."""
        _, jj = self.tree.query(points_m, k=k)
        jj = jj.reshape(len(points_m), -1)
        df = np.abs(self.frac[jj] - frac[:, None])
        df = np.minimum(df, 1.0 - df) if self.closed else df
        ok = df <= window
        first = np.argmax(ok, axis=1)  # nearest candidate on this branch (k-d results are sorted)
        return np.where(ok.any(axis=1), jj[np.arange(len(jj)), first], -1)

    def __call__(self, points_m: np.ndarray, frac: np.ndarray | None = None, window: float = 0.125) -> np.ndarray:
        """Distances; with ``frac`` (lap fraction of each point) only edge parts within ``window`` of it
        count, so the other branch of a figure-of-eight is not an edge."""
        fine, n = self.fine, len(self.fine)
        if frac is None or self.frac is None:
            _, j = self.tree.query(points_m)
        else:
            points_m = np.asarray(points_m, float)
            frac = np.asarray(frac, float)
            j = self._on_branch(points_m, frac, window, min(16, n))
            far = j < 0  # no candidate of this branch among the nearest 16: look further (near a crossing)
            if far.any():
                j_far = self._on_branch(points_m[far], frac[far], window, min(400, n))
                _, j0 = self.tree.query(points_m[far][j_far < 0])
                j_far[j_far < 0] = j0
                j[far] = j_far
        best = np.full(len(points_m), np.inf)
        for off in (-1, 0):  # segment before and after the nearest vertex
            a_i = j + off
            if self.closed:
                a_i, b_i = a_i % n, (a_i + 1) % n
            else:
                a_i = np.clip(a_i, 0, n - 2)
                b_i = a_i + 1
            a, b = fine[a_i], fine[b_i]
            ab = b - a
            t = np.einsum("ij,ij->i", points_m - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
            t = np.clip(t, 0.0, 1.0)
            best = np.minimum(best, np.hypot(*(a + ab * t[:, None] - points_m).T))
        return best


def distance_to_polyline(points_m: np.ndarray, poly_m: np.ndarray, closed: bool) -> np.ndarray:
    """Distance (m) from each point to a polyline (see :class:`EdgeDistance`)."""
    return EdgeDistance(poly_m, closed)(points_m)
