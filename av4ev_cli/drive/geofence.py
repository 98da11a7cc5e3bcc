"""Where a point is on the track: nearest centre-line point, arc length, signed lateral offset.

Used by the geofence (a localised position more than a margin outside the edges stops the kart),
the off-track count (a footprint corner outside an edge) and the lap counter. Lateral offset is
positive to the left of the driving direction; the edges are the widths' (w_left_m, w_right_m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from av4ev_cli.drive.arc_projection import ArcProjection
from av4ev_cli.track import Track


class TrackFrame:
    """A KD-tree over the centre line with its normals and widths; :meth:`progress_m` the exact progress."""

    def __init__(self, track: Track) -> None:
        from scipy.spatial import cKDTree

        self.track = track
        self.xy = track.xy_m
        self.normals = track.normals_left
        self.w_left = track.w_left_m
        self.w_right = track.w_right_m
        self.s = track.s_m
        self.length_m = track.length_m
        self._tree = cKDTree(self.xy)
        self._projection: ArcProjection | None = None
        # the same as plain floats, for :meth:`place` (a few points every tick)
        self._rows = list(zip(self.xy[:, 0].tolist(), self.xy[:, 1].tolist(), self.normals[:, 0].tolist(),
                              self.normals[:, 1].tolist(), self.w_left.tolist(), self.w_right.tolist(), strict=True))

    def locate(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(index (K,), lateral offset (K,) m, left +) of points (K, 2)."""
        p = np.asarray(pts, dtype=float).reshape(-1, 2)
        _, i = self._tree.query(p)
        lat = np.einsum("ij,ij->i", p - self.xy[i], self.normals[i])
        return i, lat

    def outside_m(self, pts: np.ndarray) -> np.ndarray:
        """How far each point is beyond the nearer edge (m; <= 0 inside)."""
        i, lat = self.locate(pts)
        return np.maximum(lat - self.w_left[i], -lat - self.w_right[i])

    def place(self, pts: list[tuple[float, float]]) -> list[tuple[int, float]]:
        """(nearest index, distance m beyond the nearer edge, <= 0 inside) of each of a few points: what
        :meth:`outside_m` gives, in plain Python after the one KD-tree query (it runs every tick)."""
        _, index = self._tree.query(pts)
        out = []
        for (x_m, y_m), i in zip(pts, index.tolist(), strict=True):
            cx, cy, nx, ny, w_left, w_right = self._rows[i]
            lat = (x_m - cx) * nx + (y_m - cy) * ny
            out.append((i, max(lat - w_left, -lat - w_right)))
        return out

    def progress_m(self, pts: np.ndarray) -> np.ndarray:
        """The arc length (K,) m of each point's projection on the centre line (not its nearest point's)."""
        if self._projection is None:
            self._projection = ArcProjection(self.xy, self.track.closed)
        return self._projection.project(pts)[0]


def footprint(x_m: float, y_m: float, yaw_rad: float, length_m: float, width_m: float,
              rear_overhang_m: float) -> np.ndarray:
    """The 4 corners (4, 2) of the kart's rectangle; the pose is the rear-axle centre."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    xs = np.array([length_m - rear_overhang_m, length_m - rear_overhang_m, -rear_overhang_m, -rear_overhang_m])
    ys = np.array([width_m / 2, -width_m / 2, -width_m / 2, width_m / 2])
    return np.column_stack([x_m + c * xs - s * ys, y_m + s * xs + c * ys])


@dataclass
class OffTrackCounter:
    """Counts the times any footprint corner goes from all inside to outside an edge."""

    frame: TrackFrame
    events: int = 0
    outside: bool = False
    max_outside_m: float = 0.0
    least_margin_m: float = math.inf  # the footprint's least margin inside the nearer edge (negative: outside)

    def __call__(self, corners: np.ndarray) -> bool:
        return self.feed(float(self.frame.outside_m(corners).max()))

    def feed(self, d: float) -> bool:
        """The largest outside distance (m) of the corners this tick; True while off the track."""
        now = d > 0.0
        if now and not self.outside:
            self.events += 1
        self.outside = now
        self.max_outside_m = max(self.max_outside_m, d)
        self.least_margin_m = min(self.least_margin_m, -d)
        return now


def geofence_breached(frame: TrackFrame, x_m: float, y_m: float, margin_m: float) -> bool:
    """True if (x, y) lies more than ``margin_m`` outside the track edges."""
    return bool(frame.outside_m(np.array([[x_m, y_m]]))[0] > margin_m)
