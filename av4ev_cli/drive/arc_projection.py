"""Points projected onto a polyline: the arc length of the nearest point on it, the signed lateral offset and
the foot, in one vectorised look-up (the centre line's continuous progress, the race line's distance).

The nearest point is searched on the segments next to the :data:`NEIGHBOURS` nearest vertices (a KD-tree),
which finds it for any point within a few metres of a line whose vertices are up to a few metres apart.
Local ENU metres; the lateral offset is positive to the left of the line's direction.
"""

from __future__ import annotations

import numpy as np

from av4ev_cli.polyline import loop, segment_lengths

NEIGHBOURS = 3  # vertices whose two segments are tried


class ArcProjection:
    """A polyline (N, 2) in driving order, closed or not, ready for projections."""

    def __init__(self, xy_m: np.ndarray, closed: bool) -> None:
        from scipy.spatial import cKDTree

        self.xy = np.asarray(xy_m, dtype=float)
        self.closed = closed
        seg = segment_lengths(self.xy, closed)
        self.s_m = np.concatenate([[0.0], np.cumsum(seg)])  # at each vertex (and the closing one when closed)
        self.length_m = float(self.s_m[-1])
        ends = loop(self.xy, closed)
        self.a, self.ab = ends[:-1], np.diff(ends, axis=0)  # segment starts and directions
        self.ab2 = np.maximum(np.einsum("ij,ij->i", self.ab, self.ab), 1e-18)
        self._tree = cKDTree(self.xy)

    def _segments(self, vertex: np.ndarray) -> np.ndarray:
        """The segments (K, 2 * NEIGHBOURS) touching each point's nearest vertices."""
        n_seg = len(self.a)
        before = vertex - 1
        before = before % n_seg if self.closed else np.maximum(before, 0)
        after = np.minimum(vertex, n_seg - 1)
        return np.concatenate([before, after], axis=1)

    def project(self, pts_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(arc length (K,) m in [0, length], lateral offset (K,) m, left +, foot (K, 2)) of points (K, 2)."""
        p = np.asarray(pts_m, dtype=float).reshape(-1, 2)
        k = min(NEIGHBOURS, len(self.xy))
        _, vertex = self._tree.query(p, k=k)
        seg = self._segments(np.asarray(vertex).reshape(len(p), k))
        rel = p[:, None, :] - self.a[seg]
        u = np.clip(np.einsum("kjd,kjd->kj", rel, self.ab[seg]) / self.ab2[seg], 0.0, 1.0)
        off = rel - self.ab[seg] * u[..., None]
        best = np.argmin(np.einsum("kjd,kjd->kj", off, off), axis=1)
        rows = np.arange(len(p))
        s_seg, u_best, off_best = seg[rows, best], u[rows, best], off[rows, best]
        ab = self.ab[s_seg]
        side = np.sign(ab[:, 0] * off_best[:, 1] - ab[:, 1] * off_best[:, 0])
        lateral = side * np.hypot(off_best[:, 0], off_best[:, 1])
        s = self.s_m[s_seg] + u_best * np.sqrt(self.ab2[s_seg])
        return s, lateral, p - off_best

    def crossing_m(self, point_m: np.ndarray, normal: np.ndarray) -> float:
        """Arc length where the line crosses, going forward, the line through ``point_m`` across ``normal`` (the
        direction it is crossed in), nearest that point; the point's projection when it never crosses."""
        g = (loop(self.xy, self.closed) - point_m) @ normal
        forward = np.flatnonzero((g[:-1] < 0.0) & (g[1:] >= 0.0))
        if forward.size == 0:
            return float(self.project(np.asarray(point_m)[None, :])[0][0])
        frac = -g[forward] / (g[forward + 1] - g[forward])
        hit = self.a[forward] + self.ab[forward] * frac[:, None]
        i = int(np.argmin(np.hypot(*(hit - point_m).T)))
        return float(self.s_m[forward[i]] + frac[i] * np.sqrt(self.ab2[forward[i]]))
