"""The one track model: centre line with widths, optional boundaries and race line.

Frame: local ENU metres, x east, y north. Point order is the driving direction;
the first centre-line point is the start/finish line. ``w_right_m``/``w_left_m``
are the distances from the centre line to the right/left edge, measured along
the centre line's normal (left normal = tangent rotated +90 degrees).

The YAML file format is documented in ``docs/files.md``. Modules: :mod:`.track_schema`
(the file's schema), this one (the model, :func:`load_track`), :mod:`.track_io` (the one
writer: :func:`save_track`, and the ``raceline:`` block update).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from av4ev_cli.config import load_model
from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin
from av4ev_cli.polyline import left_normals, segment_lengths, unit_tangents
from av4ev_cli.track_schema import TrackFile

__all__ = ["Track", "TrackFile", "check_polyline", "check_sectors", "load_track", "repeated_points", "track_from_file"]

DUPLICATE_TOL_M = 1e-6  # consecutive points closer than this are duplicates
REPEAT_TOL_M = 2e-4  # files keep 0.1 mm: points closer than this may be written as one (importers drop them)


@dataclass(frozen=True, eq=False)
class Track:
    """A track in the local frame (metres). Arrays are read-only by convention."""

    name: str
    xy_m: np.ndarray  # (N, 2) centre line, driving order
    w_right_m: np.ndarray  # (N,)
    w_left_m: np.ndarray  # (N,)
    closed: bool
    origin: Origin | None = None
    projection: str = "enu"
    source: str = ""
    license: str | None = None
    left_m: np.ndarray | None = None  # (L, 2) measured left boundary
    right_m: np.ndarray | None = None  # (R, 2) measured right boundary
    raceline: np.ndarray | None = None  # (M, 3) x_m, y_m, v_mps
    sectors_m: tuple[float, ...] | None = None  # sector lines, m along the centre line after the start line
    path: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_polyline(self.xy_m, self.closed, "centerline", self.path)
        if self.sectors_m is not None:
            check_sectors(self.sectors_m, self.length_m, self.path)

    # --- geometry -------------------------------------------------------
    @property
    def n_points(self) -> int:
        return int(len(self.xy_m))

    @property
    def segment_lengths_m(self) -> np.ndarray:
        """Length of each segment; for a closed track the last one closes the loop (N values)."""
        return segment_lengths(self.xy_m, self.closed)

    @property
    def s_m(self) -> np.ndarray:
        """Arc length at each centre-line point, starting at 0 (N values)."""
        seg = self.segment_lengths_m
        return np.concatenate([[0.0], np.cumsum(seg[: self.n_points - 1])])

    @property
    def length_m(self) -> float:
        """Centre-line length, including the closing segment of a closed track."""
        return float(self.segment_lengths_m.sum())

    @property
    def tangents(self) -> np.ndarray:
        """Unit tangents (N, 2), central differences (periodic when closed)."""
        return unit_tangents(self.xy_m, self.closed)

    @property
    def normals_left(self) -> np.ndarray:
        """Unit normals pointing to the left of the driving direction (N, 2)."""
        return left_normals(self.xy_m, self.closed)

    @property
    def left_edge_m(self) -> np.ndarray:
        """Left edge from the widths (N, 2)."""
        return self.xy_m + self.normals_left * self.w_left_m[:, None]

    @property
    def right_edge_m(self) -> np.ndarray:
        """Right edge from the widths (N, 2)."""
        return self.xy_m - self.normals_left * self.w_right_m[:, None]

    @property
    def width_m(self) -> np.ndarray:
        """Total width, left plus right (N,)."""
        return self.w_left_m + self.w_right_m

    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) edge polylines: the measured ones if present, else from the widths."""
        left = self.left_m if self.left_m is not None else self.left_edge_m
        right = self.right_m if self.right_m is not None else self.right_edge_m
        return left, right

    def require_origin(self, purpose: str) -> Origin:
        """The origin, or an InputError saying ``purpose`` needs one."""
        if self.origin is None:
            where = str(self.path) if self.path else self.name
            raise InputError(
                f"track has no origin (lat/lon), which {purpose} needs; "
                "add 'origin: {lat: .., lon: .., alt: ..}' to the file, or import the track again with its origin",
                where,
            )
        return self.origin

    # --- transforms -----------------------------------------------------
    def reversed(self) -> Track:
        """The same track driven the other way (left and right swap)."""
        rl = self.raceline[::-1].copy() if self.raceline is not None else None
        xy = self.xy_m[::-1].copy()
        wr, wl = self.w_left_m[::-1].copy(), self.w_right_m[::-1].copy()
        if self.closed:  # keep the same start/finish point first
            xy, wr, wl = np.roll(xy, 1, axis=0), np.roll(wr, 1), np.roll(wl, 1)
        return replace(
            self,
            xy_m=xy,
            w_right_m=wr,
            w_left_m=wl,
            left_m=None if self.right_m is None else self.right_m[::-1].copy(),
            right_m=None if self.left_m is None else self.left_m[::-1].copy(),
            raceline=rl,
            sectors_m=None if self.sectors_m is None else tuple(sorted(self.length_m - s for s in self.sectors_m)),
        )

    def with_start_near(self, x_m: float, y_m: float) -> Track:
        """Closed track rotated so the centre-line point nearest (x, y) comes first."""
        if not self.closed:
            raise InputError("needs a closed track; an open track starts at its first point", "start_xy")
        i = int(np.argmin(np.hypot(self.xy_m[:, 0] - x_m, self.xy_m[:, 1] - y_m)))
        moved_m = float(self.s_m[i])
        sectors = None if self.sectors_m is None else tuple(sorted(
            (s - moved_m) % self.length_m for s in self.sectors_m if (s - moved_m) % self.length_m > 0))
        return replace(
            self,
            xy_m=np.roll(self.xy_m, -i, axis=0),
            w_right_m=np.roll(self.w_right_m, -i),
            w_left_m=np.roll(self.w_left_m, -i),
            sectors_m=sectors or None,
        )


def check_polyline(xy: np.ndarray, closed: bool, what: str, path: Path | None = None) -> None:
    """Raise InputError for fewer than 3 points, non-finite or duplicate consecutive points."""
    where = str(path) if path else None
    xy = np.asarray(xy)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InputError(f"{what}: expected N x 2 coordinates, got shape {xy.shape}", where)
    if len(xy) < 3:
        raise InputError(f"{what}: needs at least 3 points, got {len(xy)}", where)
    bad = np.flatnonzero(~np.isfinite(xy).all(axis=1))
    if bad.size:
        raise InputError(f"{what}[{bad[0]}]: coordinates must be finite numbers", where)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    dup = np.flatnonzero(seg < DUPLICATE_TOL_M)
    if dup.size:
        i = int(dup[0]) + 1
        raise InputError(f"{what}[{i}]: duplicate of point {i - 1} (consecutive points must differ)", where)
    if closed and math.hypot(*(xy[-1] - xy[0])) < DUPLICATE_TOL_M:
        raise InputError(f"{what}[{len(xy) - 1}]: duplicate of point 0", where)


def check_sectors(sectors_m: tuple[float, ...], length_m: float, path: Path | None = None) -> None:
    """Raise InputError unless the sector lines lie strictly inside the lap and increase."""
    where = str(path) if path else None
    for i, s in enumerate(sectors_m):
        if not (math.isfinite(s) and 0.0 < s < length_m):
            raise InputError(f"sectors[{i}]: must lie on the lap, after the start/finish line and before it comes "
                             f"round again (0 < s < {length_m:.1f} m, the centre line's length), got {s}", where)
        if i and s <= sectors_m[i - 1]:
            raise InputError(f"sectors[{i}]: the sector lines must increase along the lap, got {s} after "
                             f"{sectors_m[i - 1]}", where)


def repeated_points(xy: np.ndarray, closed: bool, tol_m: float = REPEAT_TOL_M) -> np.ndarray:
    """Mask (N,) of the points to drop: within ``tol_m`` of the last point kept, and a closed
    line's last point when it is back within ``tol_m`` of the first. One pass, greedy."""
    xy = np.asarray(xy, float)
    drop = np.zeros(len(xy), dtype=bool)
    if len(xy) == 0:
        return drop
    seg = np.hypot(*np.diff(xy, axis=0).T)
    if (seg <= tol_m).any():  # only then can the last kept point differ from the predecessor
        last = xy[0]
        for i in range(1, len(xy)):
            if math.hypot(*(xy[i] - last)) <= tol_m:
                drop[i] = True
            else:
                last = xy[i]
    kept = np.flatnonzero(~drop)
    if closed and kept.size > 1 and math.hypot(*(xy[kept[-1]] - xy[0])) <= tol_m:
        drop[kept[-1]] = True
    return drop


def _drop_closing_repeat(xy: np.ndarray, closed: bool) -> slice:
    if closed and len(xy) > 1 and math.hypot(*(xy[-1] - xy[0])) < DUPLICATE_TOL_M:
        return slice(0, len(xy) - 1)
    return slice(0, len(xy))


def track_from_file(model: TrackFile, path: Path | None = None) -> Track:
    """Build a Track from a validated TrackFile (drops a closed loop's repeated last point)."""
    c = np.array([[p.x, p.y, p.w_right, p.w_left] for p in model.centerline], dtype=float).reshape(-1, 4)
    keep = _drop_closing_repeat(c[:, :2], model.closed)
    c = c[keep]
    origin = model.origin

    def poly(points: list[tuple[float, float]] | None, what: str) -> np.ndarray | None:
        if points is None:
            return None
        a = np.array(points, dtype=float).reshape(-1, 2)
        a = a[_drop_closing_repeat(a, model.closed)]
        check_polyline(a, model.closed, what, path)
        return a

    rl = None
    if model.raceline is not None:
        rl = np.array([[p.x, p.y, p.v] for p in model.raceline], dtype=float).reshape(-1, 3)
        rl = rl[_drop_closing_repeat(rl[:, :2], model.closed)]
        check_polyline(rl[:, :2], model.closed, "raceline", path)
    return Track(
        name=model.name,
        xy_m=c[:, :2].copy(),
        w_right_m=c[:, 2].copy(),
        w_left_m=c[:, 3].copy(),
        closed=model.closed,
        origin=origin,
        projection=model.projection,
        source=model.source,
        license=model.license,
        left_m=poly(model.left, "left"),
        right_m=poly(model.right, "right"),
        raceline=rl,
        sectors_m=None if model.sectors is None else tuple(float(s) for s in model.sectors),
        path=path,
    )


def load_track(path: Path) -> Track:
    """Load and validate a track YAML file. InputError (one line) on any problem."""
    path = Path(path)
    return track_from_file(load_model(TrackFile, path), path)

