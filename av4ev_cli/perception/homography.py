"""Fitting the image -> BEV homography from point pairs or a checkerboard on the ground.

Ground points are metres in the vehicle frame from the calibration's reference point (x forward,
y left, ROS REP 103). Exactly 4 pairs: cv2.getPerspectiveTransform (exact, as in the paper);
more: cv2.findHomography with RANSAC, refined on the inliers. Degenerate input is refused with an
:class:`InputError` naming the parameter (``image_points``, ``ground_points``, ``image_size``,
``image``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from av4ev_cli import parse
from av4ev_cli.errors import InputError
from av4ev_cli.perception.calibration import ground_to_bev_matrix

RANSAC_PX = 3.0  # BEV px: inlier threshold of the robust fit
MAX_TURN_DEG = 45.0  # up the image must map within this of forward (+x): a forward camera, not a turned fit


@dataclass
class Fit:
    """A fitted homography (image px -> BEV px) and how well it reproduces the pairs."""

    homography: np.ndarray
    rms_px: float  # ground points projected into the image vs the measured image points
    rms_m: float  # image points projected onto the ground vs the measured ground points
    inliers: np.ndarray  # bool per pair
    method: str  # "exact" (4 pairs) or "ransac"


@dataclass(frozen=True)
class Orientation:
    """How a fit lays the image on the ground, at the image's centre column: ``mirrored`` (the image's
    right goes to the ground's left: left and right swapped) and ``turn_deg``, where up the image goes,
    in degrees counter-clockwise from forward (+x). A forward camera: not mirrored, |turn| <= 45 deg."""

    mirrored: bool
    turn_deg: float

    @property
    def ok(self) -> bool:
        return not self.mirrored and abs(self.turn_deg) <= MAX_TURN_DEG


class Misoriented(InputError):
    """A fit that is mirrored or turned (exit 2): the message says what to swap; ``orientation`` how."""

    def __init__(self, orientation: Orientation, message: str, where: str) -> None:
        self.orientation = orientation
        super().__init__(message, where)


def orientation(h: np.ndarray, image_pts: np.ndarray, image_size: tuple[int, int],
                vehicle_px: tuple[float, float], resolution_m_per_px: float) -> Orientation:
    """The orientation of the image -> ground map ``A^-1 H`` (ground in the vehicle frame, x forward,
    y left) at the image's centre column and the pairs' median row (their centroid if that point is
    beyond the horizon). The sign of its Jacobian's determinant is the handedness: image right and
    down (u, v) go to ground right and back for a real camera, a determinant < 0."""
    g = np.linalg.inv(ground_to_bev_matrix(vehicle_px, resolution_m_per_px)) @ h
    p0 = np.array([(image_size[0] - 1) / 2.0, float(np.median(image_pts[:, 1])), 1.0])
    w_pts = (np.concatenate([image_pts, np.ones((len(image_pts), 1))], axis=1) @ g.T)[:, 2]
    if np.sign((g @ p0)[2]) != np.sign(np.median(w_pts)):
        p0 = np.append(image_pts.mean(axis=0), 1.0)
    q = g @ p0
    x0, y0, w0 = q
    # d(ground)/d(u, v) of (x/w, y/w): (g_row * w - q * g_w_row) / w^2
    jac = (g[:2, :2] * w0 - np.outer(q[:2], g[2, :2])) / (w0 * w0)
    up = -jac[:, 1]  # where moving up the image (-v) goes on the ground
    turn = math.degrees(math.atan2(up[1], up[0]))
    return Orientation(mirrored=bool(np.linalg.det(jac) > 0), turn_deg=turn)


def check_orientation(h: np.ndarray, image_pts: np.ndarray, image_size: tuple[int, int],
                      vehicle_px: tuple[float, float], resolution_m_per_px: float) -> None:
    """:class:`Misoriented` (``ground_points``) for a mirrored or turned fit, saying what to swap."""
    o = orientation(h, image_pts, image_size, vehicle_px, resolution_m_per_px)
    if o.ok:
        return
    if o.mirrored and abs(o.turn_deg) <= MAX_TURN_DEG:
        msg = ("the fit is mirrored: the ground points' left and right are swapped (y is positive to the kart's "
               "left, x forward); swap the left and right ground points, or the sign of their y")
    elif o.mirrored:
        msg = (f"the fit is mirrored and turns the ground {o.turn_deg:+.0f} deg: the ground points read as Y,X; "
               "give each as X,Y (x forward, y left)")
    else:
        msg = (f"the fit turns the ground {o.turn_deg:+.0f} deg (up the image must be forward, +x); check the "
               "ground points' order against the image points' (x forward, y left)")
    raise Misoriented(o, msg, "ground_points")


def _check_distinct(pts: np.ndarray, tol: float, unit: str, where: str) -> None:
    for i, j in itertools.combinations(range(len(pts)), 2):
        if np.hypot(*(pts[i] - pts[j])) < tol:
            raise InputError(f"points {i + 1} and {j + 1} are the same ({pts[i][0]:g},{pts[i][1]:g}); "
                             f"expected distinct points (at least {tol:g} {unit} apart)", where)


def _check_collinear(pts: np.ndarray, tol: float, unit: str, where: str) -> None:
    span = float(np.ptp(pts, axis=0).max())
    lim = max(tol, 0.01 * span)
    if len(pts) == 4:
        for i, j, k in itertools.combinations(range(4), 3):
            d = pts[j] - pts[i]
            e = pts[k] - pts[i]
            off = abs(d[0] * e[1] - d[1] * e[0]) / max(np.hypot(*d), 1e-12)
            if off < lim:
                raise InputError(f"points {i + 1}, {j + 1} and {k + 1} lie on one line (within {off:.3g} {unit}); "
                                 "expected four points with no three in a line", where)
        return
    c = pts - pts.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False)
    if s[1] * 2.0 / math.sqrt(len(pts)) < lim:
        raise InputError(f"the {len(pts)} points lie on one line; expected points spread over an area", where)


def check_pairs(image_pts: np.ndarray, ground_pts: np.ndarray, image_size: tuple[int, int],
                raw_pts: np.ndarray | None = None) -> None:
    """InputError for too few, unequal, duplicate, collinear or out-of-image points.

    ``raw_pts``: the pixels as measured in the raw frame, when ``image_pts`` are undistorted ones
    (the frame-size check is on what was measured).
    """
    if len(image_pts) != len(ground_pts):
        raise InputError(f"{len(image_pts)} image points but {len(ground_pts)} ground points; expected pairs",
                         "ground_points")
    if len(image_pts) < 4:
        raise InputError(f"{len(image_pts)} points, expected at least 4 (4: exact, more: robust fit)", "image_points")
    w, h = image_size
    for i, (u, v) in enumerate(image_pts if raw_pts is None else raw_pts):
        if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
            raise InputError(f"point {i + 1} ({u:g},{v:g}) lies outside the {w}x{h} image; the image size "
                             "contradicts the points (wrong image or wrong resolution?)", "image_points")
    for i, (x, _y) in enumerate(ground_pts):
        if x <= 0:
            raise InputError(f"point {i + 1} has x = {x:g} m; ground points must lie ahead of the reference point "
                             "(x forward, y left, metres)", "ground_points")
    _check_distinct(image_pts, 1.0, "px", "image_points")
    _check_distinct(ground_pts, 0.01, "m", "ground_points")
    _check_collinear(image_pts, 2.0, "px", "image_points")
    _check_collinear(ground_pts, 0.02, "m", "ground_points")


def fit_homography(image_pts: np.ndarray, ground_pts: np.ndarray, image_size: tuple[int, int],
                   vehicle_px: tuple[float, float], resolution_m_per_px: float,
                   camera_matrix: np.ndarray | None = None, distortion: np.ndarray | None = None) -> Fit:
    """Fit image px -> BEV px from pairs (image px, ground metres); checks the input first.

    With ``camera_matrix`` and ``distortion`` the image points are raw pixels, undistorted
    (cv2.undistortPoints) before the fit, so the homography is for the undistorted image.
    """
    import cv2

    image_pts = np.asarray(image_pts, dtype=np.float64).reshape(-1, 2)
    ground_pts = np.asarray(ground_pts, dtype=np.float64).reshape(-1, 2)
    raw = None
    if camera_matrix is not None and distortion is not None and len(image_pts):
        raw = image_pts
        image_pts = cv2.undistortPoints(raw.reshape(-1, 1, 2), camera_matrix, distortion,
                                        P=camera_matrix).reshape(-1, 2).astype(np.float64)
    check_pairs(image_pts, ground_pts, image_size, raw)
    a = ground_to_bev_matrix(vehicle_px, resolution_m_per_px)
    bev = ground_pts @ a[:2, :2].T + a[:2, 2]
    if len(image_pts) == 4:
        h = cv2.getPerspectiveTransform(image_pts.astype(np.float32), bev.astype(np.float32))
        inl = np.ones(4, dtype=bool)
        method = "exact"
    else:
        h, m = cv2.findHomography(image_pts, bev, cv2.RANSAC, RANSAC_PX)
        if h is None or m is None or int(m.sum()) < 4:
            raise InputError("no homography fits these points (fewer than 4 agree); check the pairs", "image_points")
        inl = m.ravel().astype(bool)
        h2, _ = cv2.findHomography(image_pts[inl], bev[inl], 0)
        if h2 is not None:
            h = h2
        method = "ransac"
    h = np.asarray(h, dtype=np.float64)
    if not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-15:
        raise InputError("the points give a degenerate homography; check the pairs", "image_points")
    h = h / h[2, 2]
    _check_horizon(h, image_pts, image_size if raw is None else None)
    check_orientation(h, image_pts, image_size, vehicle_px, resolution_m_per_px)
    rms_px, rms_m = reprojection_rms(h, image_pts, ground_pts, vehicle_px, resolution_m_per_px)
    return Fit(h, rms_px, rms_m, inl, method)


def _check_horizon(h: np.ndarray, image_pts: np.ndarray, image_size: tuple[int, int] | None) -> None:
    """Every point, and the image's bottom row (when ``image_size`` is given), must lie on the
    ground side of the horizon."""
    ones = np.ones((len(image_pts), 1))
    c = (np.concatenate([image_pts, ones], axis=1) @ h.T)[:, 2]
    if image_size is not None:
        w, hgt = image_size
        ref = (h @ np.array([(w - 1) / 2.0, hgt - 1.0, 1.0]))[2]
    else:
        ref = float(np.median(c))
    bad = np.nonzero(np.sign(c) != np.sign(ref))[0]
    if len(bad) or abs(ref) < 1e-12:
        which = ", ".join(str(i + 1) for i in bad) or "the bottom of the image"
        raise InputError(f"point(s) {which} lie beyond the horizon of the fitted ground plane (the pairs do not "
                         "describe flat ground seen from one camera); check their order and signs", "image_points")


def reprojection_rms(h: np.ndarray, image_pts: np.ndarray, ground_pts: np.ndarray,
                     vehicle_px: tuple[float, float], resolution_m_per_px: float) -> tuple[float, float]:
    """(RMS in image px, RMS in metres on the ground) of a homography over the pairs."""
    a = ground_to_bev_matrix(vehicle_px, resolution_m_per_px)
    ones = np.ones((len(image_pts), 1))
    g_h = np.concatenate([ground_pts, ones], axis=1) @ (np.linalg.inv(h) @ a).T
    img_back = g_h[:, :2] / g_h[:, 2:3]
    i_h = np.concatenate([image_pts, ones], axis=1) @ (np.linalg.inv(a) @ h).T
    gnd = i_h[:, :2] / i_h[:, 2:3]
    rms_px = float(np.sqrt(np.mean(np.sum((img_back - image_pts) ** 2, axis=1))))
    rms_m = float(np.sqrt(np.mean(np.sum((gnd - ground_pts) ** 2, axis=1))))
    return rms_px, rms_m


def parse_board(spec: str, where: str = "checkerboard") -> tuple[int, int]:
    """``"COLSxROWS"`` (inner corners, 2 to 200 each) -> (cols, rows)."""
    return parse.size(spec, where, "COLSxROWS inner corners", "7x5", least=2, most=200)


def board_points(bgr: np.ndarray, cols: int, rows: int, square_m: float, origin_x_m: float, origin_y_m: float,
                 yaw_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Detect a checkerboard lying flat on the ground: (image px, ground m) of its inner corners.

    Board frame: the origin is the inner corner nearest the kart on the left (bottom left in the
    image); rows of corners run to the right, columns away from the camera. With ``yaw_deg`` = 0
    the board's "away" axis is the vehicle's x; ``yaw_deg`` turns the board counter-clockwise.
    """
    import cv2

    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if bgr.ndim == 3 else bgr
    # A quick search first, refined with cornerSubPix; the exhaustive, accurate one if it fails.
    ok, corners = cv2.findChessboardCornersSB(gray, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
    if ok and corners is not None:
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 0.01)
        corners = cv2.cornerSubPix(gray, corners.astype(np.float32), (5, 5), (-1, -1), crit)
    else:
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        ok, corners = cv2.findChessboardCornersSB(gray, (cols, rows), flags=flags)
    if not ok or corners is None:
        raise InputError(f"no {cols}x{rows} checkerboard (inner corners) found in the image; check the size, "
                         "the light and that the whole board is in view", "image")
    grid = corners.reshape(rows, cols, 2).astype(np.float64)
    if cols == rows:
        d_c = grid[0, -1] - grid[0, 0]
        if abs(d_c[1]) > abs(d_c[0]):  # the column index runs up the image: transpose
            grid = grid.transpose(1, 0, 2)
    if (grid[0, -1] - grid[0, 0])[0] < 0:
        grid = grid[:, ::-1]
    if (grid[-1, 0] - grid[0, 0])[1] > 0:
        grid = grid[::-1, :]
    r_idx, c_idx = np.mgrid[0:grid.shape[0], 0:grid.shape[1]]
    bx = r_idx.ravel() * square_m
    by = -c_idx.ravel() * square_m
    yaw = math.radians(yaw_deg)
    gx = origin_x_m + math.cos(yaw) * bx - math.sin(yaw) * by
    gy = origin_y_m + math.sin(yaw) * bx + math.cos(yaw) * by
    return grid.reshape(-1, 2), np.stack([gx, gy], axis=1)
