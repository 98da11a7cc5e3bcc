"""Build tracks from the formats teams already have.

* TUM racetrack-database CSV: ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` (closed loops).
* Two boundary surveys (left and right edge), lat/lon or local x/y CSV: the
  centre line is found midway between them, resampled evenly, and both widths
  are measured along its normals.
* AV4EV waypoint CSV ``x,y[,v]`` (no header) with a constant half width.

Every function returns ``(track, warnings)``; warnings are plain sentences for
the CLI to show. Frames: local ENU metres, x east, y north.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from av4ev_cli.errors import InputError
from av4ev_cli.files import read_input_text
from av4ev_cli.geo import Origin, geodetic_to_local, lat_lon_error
from av4ev_cli.polyline import (
    distance_to_polyline,
    left_normals,
    loop,
    moving_average,
    points_in_polygon,
    ray_distances,
    resample_polyline,
    segment_lengths,
    signed_area,
)
from av4ev_cli.track import REPEAT_TOL_M, Track, repeated_points

MAX_CSV_BYTES = 256 * 1024 * 1024
GAP_WARN_M = 10.0  # survey gaps longer than this are reported
SURVEY_REPEAT_TOL_M = 1e-3  # survey points within 1 mm of the previous one are repeats
MIN_EDGE_GAP_M = 0.5  # two edges whose points all lie this close are one line (no track is this narrow)
LAT_NAMES = ("latitude", "lat", "lat_deg")
LON_NAMES = ("longitude", "lon", "lng", "long", "lon_deg")
ALT_NAMES = ("ellipsoidal height", "alt", "altitude", "alt_m", "height", "elevation")
X_NAMES = ("x", "x_m", "east", "e")
Y_NAMES = ("y", "y_m", "north", "n")
EASTING_NAMES = ("easting",)  # projected coordinates, read with a CRS (track import --crs)
NORTHING_NAMES = ("northing",)
STATUS_NAMES = ("solution status", "status", "fix", "solution")


# --- CSV reading -------------------------------------------------------------
def _read_text(path: Path) -> str:
    return read_input_text(path, "a CSV text file", MAX_CSV_BYTES)


def _to_float(cell: str, where: str, column: str) -> float:
    try:
        v = float(cell)
    except ValueError:
        raise InputError(f"column {column}: expected a number, got {cell.strip()[:30]!r}", where) from None
    if not math.isfinite(v):
        raise InputError(f"column {column}: expected a finite number, got {cell.strip()}", where)
    return v


def read_numeric_rows(path: Path, n_min: int, n_max: int, what: str) -> np.ndarray:
    """Rows of a headerless numeric CSV (``#`` comments skipped), n_min..n_max columns."""
    text = _read_text(path)
    rows: list[list[float]] = []
    for lineno, line in enumerate(io.StringIO(text), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c for c in line.replace(";", ",").split(",")]
        cells = [c.strip() for c in cells]
        if cells and cells[-1] == "":
            cells = cells[:-1]
        where = f"{path}:{lineno}"
        if not n_min <= len(cells) <= n_max:
            cols = f"{n_min}" if n_min == n_max else f"{n_min} to {n_max}"
            raise InputError(f"expected {cols} columns ({what}), got {len(cells)}", where)
        rows.append([_to_float(c, where, str(i + 1)) for i, c in enumerate(cells)])
    if not rows:
        raise InputError(f"no data rows, expected {what}", str(path))
    width = max(len(r) for r in rows)
    return np.array([r + [math.nan] * (width - len(r)) for r in rows], dtype=float)


@dataclass
class Survey:
    """One boundary survey: points in file order, either geodetic or local."""

    lat_deg: np.ndarray | None
    lon_deg: np.ndarray | None
    alt_m: np.ndarray | None
    xy_m: np.ndarray | None
    dropped_rows: list[int]  # 1-based data rows dropped for their solution status


def _find(header: list[str], names: tuple[str, ...]) -> int | None:
    low = [h.strip().lower() for h in header]
    for n in names:
        if n in low:
            return low.index(n)
    return None


def _from_crs(xy: np.ndarray, crs: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Projected (x, y) in ``crs`` (e.g. ``EPSG:32616``) to WGS84 (lat, lon) degrees, via pyproj."""
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        src = CRS.from_user_input(crs)
    except CRSError:
        raise InputError(f"unknown coordinate reference system {crs!r}, expected e.g. EPSG:32616", "crs") from None
    if src.is_geographic:
        raise InputError(f"{crs} is geographic (degrees); give the survey's latitude/longitude columns instead "
                         "and leave out the CRS", "crs")
    lon, lat = Transformer.from_crs(src, "EPSG:4326", always_xy=True).transform(xy[:, 0], xy[:, 1])
    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    bad = lat_lon_error(lat, lon)
    if bad is not None:
        raise InputError(f"x/y in {crs} do not map to a place on Earth: {bad[1]}", f"{where}:{bad[0] + 2}")
    return lat, lon


def read_survey(path: Path, crs: str | None = None) -> Survey:
    """Read a boundary survey CSV: lat/lon columns (header), x/y columns, or two bare numbers.

    ``crs``: the x/y (Easting/Northing) columns are projected coordinates in that CRS; they
    are converted to latitude/longitude (lat/lon columns, if any, are not used).
    """
    s = _read_survey(path, projected=crs is not None)
    if crs is None:
        return s
    lat, lon = _from_crs(s.xy_m, crs, str(path))  # type: ignore[arg-type]
    return Survey(lat, lon, s.alt_m, None, s.dropped_rows)


def _read_survey(path: Path, projected: bool = False) -> Survey:
    """The survey's points; ``projected``: use the Easting/Northing (x/y) columns even when
    latitude/longitude columns are present too, and keep the heights."""
    text = _read_text(path)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("no data rows, expected a boundary survey (latitude/longitude or x,y)", str(path))
    first = next(csv.reader([lines[0]]))
    try:
        [float(c) for c in first if c.strip()]
        has_header = False
    except ValueError:
        has_header = True
    if not has_header:
        rows = read_numeric_rows(path, 2, 3, "x,y in metres")
        return Survey(None, None, None, rows[:, :2], [])
    reader = csv.reader(lines)
    header = next(reader)
    ilat, ilon = _find(header, LAT_NAMES), _find(header, LON_NAMES)
    if projected:
        ix, iy = _find(header, EASTING_NAMES + X_NAMES), _find(header, NORTHING_NAMES + Y_NAMES)
    else:
        ix, iy = _find(header, X_NAMES), _find(header, Y_NAMES)
    ialt, istat = _find(header, ALT_NAMES), _find(header, STATUS_NAMES)
    geodetic = not projected and ilat is not None and ilon is not None
    if not geodetic and (ix is None or iy is None):
        wanted = "Easting/Northing or x/y columns (a CRS was given)" if projected else \
            "Latitude/Longitude or x/y columns"
        raise InputError(f"header {','.join(h.strip() for h in header)[:80]!r} has no {wanted}", f"{path}:1")
    cols = (ilat, ilon) if geodetic else (ix, iy)
    assert cols[0] is not None and cols[1] is not None
    a_col, b_col = cols[0], cols[1]
    vals, alts, status = [], [], []
    for k, row in enumerate(reader, start=2):
        where = f"{path}:{k}"
        if max(a_col, b_col) >= len(row):
            raise InputError(f"row has {len(row)} columns, header has {len(header)}", where)
        vals.append((_to_float(row[a_col], where, header[a_col].strip()), _to_float(row[b_col], where, header[b_col].strip())))
        alts.append(_to_float(row[ialt], where, header[ialt].strip()) if ialt is not None and ialt < len(row) and row[ialt].strip() else math.nan)
        status.append(row[istat].strip().upper() if istat is not None and istat < len(row) else "")
    if not vals:
        raise InputError("no data rows after the header", str(path))
    a = np.array(vals)
    keep = np.ones(len(a), bool)
    dropped: list[int] = []
    if istat is not None and "FIX" in status:
        keep = np.array([s == "FIX" for s in status])
        dropped = [int(i) + 1 for i in np.flatnonzero(~keep)]
    heights = np.array(alts)[keep] if ialt is not None else None  # NaN: a row without its height
    if geodetic:
        lat, lon = a[:, 0], a[:, 1]
        bad = lat_lon_error(lat, lon)
        if bad is not None:
            raise InputError(bad[1], f"{path}:{bad[0] + 2}")
        return Survey(lat[keep], lon[keep], heights, None, dropped)
    return Survey(None, None, heights if projected else None, a[keep], dropped)


# --- geometry helpers --------------------------------------------------------
def drop_consecutive_duplicates(xy: np.ndarray, closed: bool) -> tuple[np.ndarray, int]:
    """Remove survey points within 1 mm of the previous one kept (and a closed loop's repeated end)."""
    drop = repeated_points(xy, closed, SURVEY_REPEAT_TOL_M)
    return xy[~drop], int(drop.sum())


def spline_densify(xy: np.ndarray, step_m: float, closed: bool) -> np.ndarray:
    """A smooth curve through survey points (chord-length cubic spline), sampled every ``step_m``.

    Bridges the long gaps of a sparse survey with a curve rather than a chord.
    """
    from scipy.interpolate import CubicSpline

    pts = loop(xy, closed)
    u = np.concatenate([[0.0], np.cumsum(segment_lengths(xy, closed))])
    spline = CubicSpline(u, pts, bc_type="periodic" if closed else "natural", axis=0)
    fine = spline(np.linspace(0.0, u[-1], max(20 * len(pts), 200)))
    return resample_polyline(fine[:-1] if closed else fine, step_m, closed)


def reorder_survey(xy: np.ndarray, closed: bool, reach: int = 6) -> tuple[np.ndarray, int]:
    """Put survey points in along-track order when a few were taken out of sequence.

    Each point is projected onto a smoothed copy of the survey (a moving average over
    seven points), looking only at segments within ``reach`` indices of its own, and
    the points are sorted by that position. Returns (points, how many moved).
    """
    n = len(xy)
    if n < 8:
        return xy, 0
    sm = moving_average(xy, 7, closed)
    seg_a = sm if closed else sm[:-1]
    seg_b = np.roll(sm, -1, axis=0) if closed else sm[1:]
    m = len(seg_a)
    offs = np.arange(-reach, reach + 1)
    idx = np.arange(n)[:, None] + offs[None, :]  # candidate segments per point (unwrapped)
    cand = idx % m if closed else np.clip(idx, 0, m - 1)
    a, b = seg_a[cand], seg_b[cand]
    d = b - a
    u = np.clip(((xy[:, None, :] - a) * d).sum(axis=2) / np.maximum((d * d).sum(axis=2), 1e-12), 0.0, 1.0)
    dist = np.hypot(*(a + u[..., None] * d - xy[:, None, :]).transpose(2, 0, 1))
    best = dist.argmin(axis=1)
    rows = np.arange(n)
    pos = (idx[rows, best] if closed else cand[rows, best]) + u[rows, best]
    order = np.argsort(pos, kind="stable")
    moved = int((order != np.arange(n)).sum())
    return xy[order], moved


def _gap_warning(label: str, xy: np.ndarray, closed: bool) -> str | None:
    seg = segment_lengths(xy, closed)
    big = np.flatnonzero(seg > GAP_WARN_M)
    if not big.size:
        return None
    i = int(big[np.argmax(seg[big])])
    j = (i + 1) % len(xy)
    return (
        f"{label} survey has {big.size} gap(s) over {GAP_WARN_M:g} m between points, the largest "
        f"{seg[i]:.1f} m between points {i + 1} and {j + 1}; the edge there is interpolated"
    )


# --- importers ---------------------------------------------------------------
IMPORT_STAGES = 4  # read, clean and orient, draw the edges, find the centre line
CLOSING_GAP_RATIO = 5.0  # a closing gap this many median spacings long looks like an open stretch
OPEN_HINT = "if it is an open stretch, import it as open"


def closing_gap_warning(xy: np.ndarray, label: str) -> str | None:
    """A warning when a line read as closed has a closing gap far longer than its spacing."""
    if len(xy) < 3:
        return None
    med = float(np.median(np.hypot(*np.diff(xy, axis=0).T)))
    gap = math.hypot(*(xy[-1] - xy[0]))
    if gap <= CLOSING_GAP_RATIO * max(med, 1e-9):
        return None
    return (f"{label} is read as a closed loop, but the closing gap from the last point to the first is "
            f"{gap:.1f} m, {gap / max(med, 1e-9):.0f} times the median spacing of {med:.2f} m: "
            + OPEN_HINT)


def import_tum(path: Path, name: str | None = None, closed: bool = True) -> tuple[Track, list[str]]:
    """A TUM racetrack-database CSV (``x_m,y_m,w_tr_right_m,w_tr_left_m``); closed unless ``closed=False``.

    The warnings say when a file read as closed looks like an open stretch (its closing gap
    is over :data:`CLOSING_GAP_RATIO` median spacings).
    """
    rows = read_numeric_rows(path, 4, 4, "x_m,y_m,w_tr_right_m,w_tr_left_m")
    bad = np.flatnonzero((rows[:, 2] <= 0) | (rows[:, 3] <= 0))
    if bad.size:
        raise InputError(f"row {bad[0] + 1}: widths must be > 0, got {rows[bad[0], 2]}, {rows[bad[0], 3]}", str(path))
    rows = rows[~repeated_points(rows[:, :2], closed)]
    if len(rows) < 3:
        raise InputError(f"needs at least 3 distinct points, got {len(rows)}", str(path))
    warning = closing_gap_warning(rows[:, :2], f"{path.name}") if closed else None
    track = Track(
        name=name or path.stem,
        xy_m=rows[:, :2].copy(),
        w_right_m=rows[:, 2].copy(),
        w_left_m=rows[:, 3].copy(),
        closed=closed,
        source=f"TUM racetrack-database CSV {path.name}",
        path=path,
    )
    return track, [warning] if warning else []


def import_tum_csv(path: Path, name: str | None = None) -> Track:
    """A TUM racetrack-database CSV as a closed track (as the database's tracks are)."""
    return import_tum(path, name)[0]


def import_waypoints(
    path: Path,
    half_width_m: float,
    name: str | None = None,
    origin: Origin | None = None,
    closed: bool | None = None,
) -> tuple[Track, list[str]]:
    """An AV4EV waypoint CSV (``x,y[,v]``, no header) as a track of constant half width.

    ``closed=None`` decides from the data: closed when the last point repeats the
    first or lies within three median spacings of it. Speeds, when present, are
    kept as the track's race line (the path the original stack drove).
    """
    if not (half_width_m > 0 and math.isfinite(half_width_m)):
        raise InputError(f"must be a finite number > 0, got {half_width_m}", "half_width_m")
    rows = read_numeric_rows(path, 2, 3, "x,y[,v] in metres and m/s")
    warnings: list[str] = []
    xy = rows[:, :2]
    seg = np.hypot(*np.diff(xy, axis=0).T)
    gap = math.hypot(*(xy[-1] - xy[0]))
    if closed is None:
        closed = bool(len(xy) > 3 and gap <= 3 * max(float(np.median(seg)), 1e-6))
    drop = repeated_points(xy, closed)
    if drop.sum() > (1 if closed and gap <= REPEAT_TOL_M else 0):  # a loop's repeated end is no news
        warnings.append(f"dropped {int(drop.sum())} repeated waypoint(s)")
    rows = rows[~drop]
    if len(rows) < 3:
        raise InputError(f"needs at least 3 distinct waypoints, got {len(rows)}", str(path))
    n = len(rows)
    raceline = None
    if rows.shape[1] == 3 and np.isfinite(rows[:, 2]).all():
        if (rows[:, 2] < 0).any():
            i = int(np.flatnonzero(rows[:, 2] < 0)[0])
            raise InputError(f"row {i + 1}: speed v must be >= 0, got {rows[i, 2]}", str(path))
        raceline = rows[:, :3].copy()
    track = Track(
        name=name or path.stem,
        xy_m=rows[:, :2].copy(),
        w_right_m=np.full(n, half_width_m),
        w_left_m=np.full(n, half_width_m),
        closed=closed,
        origin=origin,
        source=f"AV4EV waypoint CSV {path.name}, half width {half_width_m:g} m",
        raceline=raceline,
    )
    return track, warnings


def _survey_xy(s: Survey, origin: Origin, projection: str) -> np.ndarray:
    """The survey in local metres; a point without a height is taken at the origin's."""
    if s.xy_m is not None:
        return s.xy_m
    assert s.lat_deg is not None and s.lon_deg is not None
    alt = np.full(len(s.lat_deg), origin.height_m) if s.alt_m is None else np.where(
        np.isfinite(s.alt_m), s.alt_m, origin.height_m)
    x, y, _ = geodetic_to_local(s.lat_deg, s.lon_deg, alt, origin, projection)  # type: ignore[arg-type]
    return np.column_stack([x, y])


def check_distinct_edges(left: np.ndarray, right: np.ndarray, closed: bool, right_path: Path) -> None:
    """InputError when the two edges are one line: every right point within MIN_EDGE_GAP_M of the left edge
    (the same survey under two names, or in the other order) would make a track with no width."""
    if len(left) < 2 or len(right) < 2:
        return
    if float(distance_to_polyline(right, left, closed).max()) < MIN_EDGE_GAP_M:
        raise InputError(f"is the same line as the left edge (every point within {MIN_EDGE_GAP_M:g} m of it); "
                         "give each edge its own survey", str(right_path))


def _first_height_m(s: Survey) -> float | None:
    """The first height the survey has (m above the ellipsoid), None if it has none."""
    if s.alt_m is None or not np.isfinite(s.alt_m).any():
        return None
    return float(s.alt_m[np.isfinite(s.alt_m)][0])


def _read_pair(left_path: Path, right_path: Path, crs: str | None, warnings: list[str]) -> tuple[Survey, Survey]:
    """Both surveys, the same kind (lat/lon or local x,y), with dropped-row warnings; InputError when the
    two are one file."""
    from av4ev_cli.files import same_file

    if same_file(left_path, right_path):
        raise InputError(f"is the same file as the left edge {left_path}; give each edge its own survey",
                         str(right_path))
    ls, rs = read_survey(left_path, crs), read_survey(right_path, crs)
    for label, s, p in (("left", ls, left_path), ("right", rs, right_path)):
        if s.dropped_rows:
            warnings.append(f"{label} survey {p.name}: dropped {len(s.dropped_rows)} point(s) without an RTK FIX "
                            f"(data rows {', '.join(map(str, s.dropped_rows[:5]))})")
    if (ls.xy_m is None) != (rs.xy_m is None):
        raise InputError("one survey is latitude/longitude and the other local x,y; use the same for both",
                         str(right_path))
    return ls, rs


def _clean_pair(left: np.ndarray, right: np.ndarray, closed: bool, paths: tuple[Path, Path],
                warnings: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Drop repeated points and put out-of-order points back in along-track order."""
    def enough(pair: tuple[np.ndarray, np.ndarray]) -> None:
        for label, pts, p in zip(("left", "right"), pair, paths, strict=True):
            if len(pts) < 3:
                raise InputError(f"{label} survey needs at least 3 distinct points, got {len(pts)}", str(p))

    left, n1 = drop_consecutive_duplicates(left, closed)
    right, n2 = drop_consecutive_duplicates(right, closed)
    enough((left, right))
    if n1 + n2:
        warnings.append(f"dropped {n1 + n2} repeated survey point(s)")
    left, m1 = reorder_survey(left, closed)
    right, m2 = reorder_survey(right, closed)
    left, _ = drop_consecutive_duplicates(left, closed)
    right, _ = drop_consecutive_duplicates(right, closed)
    enough((left, right))
    for label, moved in (("left", m1), ("right", m2)):
        if moved:
            warnings.append(f"{label} survey: {moved} point(s) were out of along-track order and were re-ordered")
    return left, right


def _orient_pair(left: np.ndarray, right: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Both edges in the driving direction, with the 'left' survey on the kart's left."""
    if not closed:  # open: the left file's order is the driving direction; the right file follows it
        if np.hypot(*(right[0] - left[0])) > np.hypot(*(right[-1] - left[0])):
            right = right[::-1].copy()
        return left, right
    want_ccw = bool(points_in_polygon(left, right).mean() > 0.5)  # left is the inner edge: drive CCW
    left = left if (signed_area(left) > 0) == want_ccw else left[::-1].copy()
    right = right if (signed_area(right) > 0) == want_ccw else right[::-1].copy()
    return left, right


def _centre_line(left_d: np.ndarray, right_d: np.ndarray, dense_step: float, spacing_m: float, closed: bool,
                 paths: tuple[Path, Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, w_left, w_right) midway between two dense edges, resampled every ``spacing_m``."""
    from scipy.ndimage import median_filter

    # First guess: from each left-edge point, cross the track along its inward normal
    # to the right edge and take the midpoint. The first crossing belongs to the same
    # stretch of track even where other stretches run close by (unlike nearest points).
    inward = -left_normals(left_d, closed)
    width = ray_distances(left_d, inward, right_d, closed)
    miss = ~np.isfinite(width)
    if miss.all():
        raise InputError("no crossing from the left survey to the right one; are they the two edges of one track?",
                         str(paths[1]))
    if miss.any():
        width[miss] = np.interp(np.flatnonzero(miss), np.flatnonzero(~miss), width[~miss])
    # A ray that slips past a kink in the edge hits a far stretch: replace such outliers.
    med = median_filter(width, size=max(5, int(round(10.0 / dense_step))) | 1, mode="wrap" if closed else "nearest")
    odd = width > 1.5 * med + 0.5
    if odd.any() and not odd.all():
        width[odd] = np.interp(np.flatnonzero(odd), np.flatnonzero(~odd), width[~odd])
    mid = left_d + inward * (0.5 * width)[:, None]
    window = max(3, int(round(4.0 / dense_step)))
    center = resample_polyline(moving_average(mid, window, closed), spacing_m, closed)
    # Refine: move each point to the middle (nearest distances to both edges, which
    # are robust once the point is on its own stretch), then smooth and resample.
    for _ in range(4):
        dl = distance_to_polyline(center, left_d, closed)
        dr = distance_to_polyline(center, right_d, closed)
        center = center + left_normals(center, closed) * (0.5 * (dl - dr))[:, None]
        center = resample_polyline(moving_average(center, max(3, int(round(3.0 / spacing_m))) | 1, closed),
                                   spacing_m, closed)
    center, wl, wr = _widths_along_normals(center, left_d, right_d, closed)
    if (wl <= 0).any() or (wr <= 0).any():
        raise InputError("the two surveys cross each other; check which file is the left edge", str(paths[0]))
    return center, wl, wr


def import_boundaries(
    left_path: Path,
    right_path: Path,
    origin: Origin | None = None,
    projection: str = "enu",
    spacing_m: float = 1.0,
    name: str | None = None,
    closed: bool | None = None,
    crs: str | None = None,
    on_stage: Callable[[], None] | None = None,
) -> tuple[Track, list[str]]:
    """A track from two edge surveys: centre line midway, widths along its normals.

    The file given as ``left`` is the kart's left edge, which fixes the driving
    direction whatever order the points were surveyed in. Uneven spacing, opposite
    point orders, long gaps and RTK-float points (dropped when a status column
    says FIX elsewhere) are handled; the returned warnings say what was done.
    ``crs`` (``EPSG:N``): the surveys' x/y columns are projected coordinates in that CRS.
    ``on_stage`` is called after each of the :data:`IMPORT_STAGES` stages (a progress bar).
    """
    stage = on_stage or (lambda: None)
    if not (spacing_m > 0 and math.isfinite(spacing_m)):
        raise InputError(f"must be a finite number > 0, got {spacing_m}", "spacing_m")
    warnings: list[str] = []
    paths = (left_path, right_path)
    ls, rs = _read_pair(left_path, right_path, crs, warnings)
    stage()
    if ls.xy_m is None:  # geodetic
        if origin is None:
            origin = Origin(float(ls.lat_deg[0]), float(ls.lon_deg[0]), _first_height_m(ls))  # type: ignore[index]
            warnings.append(f"no origin given: using the first left survey point "
                            f"{origin.lat_deg:.8f},{origin.lon_deg:.8f}")
        left, right = _survey_xy(ls, origin, projection), _survey_xy(rs, origin, projection)
    else:
        left, right = ls.xy_m, rs.xy_m  # type: ignore[assignment]
    check_distinct_edges(left, right, bool(closed), right_path)
    first_left = left[0].copy() if len(left) else None
    if closed is None:
        closed = bool(len(left) >= 3 and len(right) >= 3 and
                      (points_in_polygon(right, left).mean() > 0.9 or points_in_polygon(left, right).mean() > 0.9))
    left, right = _clean_pair(left, right, closed, paths, warnings)
    left, right = _orient_pair(left, right, closed)
    stage()
    for label, pts in (("left", left), ("right", right)):
        w = _gap_warning(label, pts, closed)
        if w:
            warnings.append(w)
    dense_step = min(0.25, spacing_m / 2)
    left_d = spline_densify(left, dense_step, closed)
    right_d = spline_densify(right, dense_step, closed)
    stage()
    center, wl, wr = _centre_line(left_d, right_d, dense_step, spacing_m, closed, paths)
    stage()
    track = Track(
        name=name or left_path.stem,
        xy_m=center,
        w_right_m=wr,
        w_left_m=wl,
        closed=closed,
        origin=origin,
        projection=projection,
        source=f"boundary surveys {left_path.name} (left) and {right_path.name} (right)",
        left_m=left_d,
        right_m=right_d,
    )
    if closed and first_left is not None:
        track = track.with_start_near(float(first_left[0]), float(first_left[1]))
    return track, warnings


def _widths_along_normals(
    center: np.ndarray, left: np.ndarray, right: np.ndarray, closed: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances from each centre point along its left normal to ``left`` and against it to ``right``.

    Where a ray misses (open ends) or slips through a kink to a far stretch (much
    longer than the shortest distance), the shortest distance to that edge is used.
    """
    n = left_normals(center, closed)
    wl = ray_distances(center, n, left, closed)
    wr = ray_distances(center, -n, right, closed)
    for w, poly in ((wl, left), (wr, right)):
        near = distance_to_polyline(center, poly, closed)
        bad = ~np.isfinite(w) | (w > 1.5 * near + 0.5)
        w[bad] = near[bad]
    return center, wl, wr
