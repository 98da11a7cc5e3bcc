"""Distances to track edges (local metres), vectorised with a k-d tree."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from av4ev_cli.track import Track


def _densify(poly: np.ndarray, closed: bool, max_seg_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Polyline with segments of at most ``max_seg_m`` (same shape), and the lap fraction of each vertex."""
    pts = np.vstack([poly, poly[:1]]) if closed else poly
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

    def __call__(self, points_m: np.ndarray, frac: np.ndarray | None = None, window: float = 0.125) -> np.ndarray:
        """Distances; with ``frac`` (lap fraction of each point) only edge parts within ``window`` of it
        count, so the other branch of a figure-of-eight is not an edge."""
        fine, n = self.fine, len(self.fine)
        if frac is None or self.frac is None:
            _, j = self.tree.query(points_m)
        else:
            k = min(400, n)
            _, jj = self.tree.query(points_m, k=k)
            df = np.abs(self.frac[jj] - np.asarray(frac)[:, None])
            df = np.minimum(df, 1.0 - df) if self.closed else df
            ok = df <= window
            first = np.argmax(ok, axis=1)  # nearest candidate on this branch (k-d results are sorted)
            j = np.where(ok.any(axis=1), jj[np.arange(len(jj)), first], jj[:, 0])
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


def boundary_distance_m(points_m: np.ndarray, poly_m: np.ndarray, closed: bool) -> np.ndarray:
    """Distance (m) from each point to a polyline (see :class:`EdgeDistance`)."""
    return EdgeDistance(poly_m, closed)(points_m)


def track_boundaries(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """(left, right) edge polylines: the measured ones if the track has them, else from the widths."""
    left = track.left_m if track.left_m is not None else track.left_edge_m
    right = track.right_m if track.right_m is not None else track.right_edge_m
    return left, right
