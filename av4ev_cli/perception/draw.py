"""Pictures for people: the perceive overlay, the calibration preview, the tune-grass contact sheet.

All return BGR uint8 arrays; the commands encode them in the format their file's suffix names
(:func:`encode_picture`) and write them (av4ev_cli.files).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.pipeline import Perception
from av4ev_cli.perception.scan import FREE, HIT, ScanResult

MAGENTA = (255, 0, 255)
GREEN, RED, BLUE, GREY, YELLOW, WHITE = (0, 200, 0), (0, 0, 255), (255, 160, 0), (140, 140, 140), (0, 220, 255), (
    255, 255, 255)


PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")  # what cv2.imencode writes


def picture_suffix(path: Path | str, where: str = "picture") -> str:
    """The picture format of a file name (its suffix, lower case); InputError (``where``) for another suffix,
    so ``--overlay x.txt`` is refused instead of getting a PNG under the wrong name."""
    from av4ev_cli.errors import InputError

    suffix = Path(path).suffix.lower()
    if suffix not in PICTURE_SUFFIXES:
        got = suffix or "no suffix"
        raise InputError(f"picture file must end in {', '.join(PICTURE_SUFFIXES)} (the suffix picks the format), "
                         f"got {got}", where)
    return suffix


def encode_picture(img: np.ndarray, path: Path | str) -> bytes:
    """``img`` encoded in the format ``path``'s suffix names (PNG, JPEG, BMP, TIFF, WebP)."""
    import cv2

    suffix = picture_suffix(path)
    ok, buf = cv2.imencode(suffix, img)
    if not ok:
        raise RuntimeError(f"{suffix} encoding failed")
    return buf.tobytes()


def encode_png(img: np.ndarray) -> bytes:
    return encode_picture(img, "x.png")


def _fit_height(img: np.ndarray, height: int) -> np.ndarray:
    import cv2

    if img.shape[0] == height:
        return img
    w = max(1, int(round(img.shape[1] * height / img.shape[0])))
    return cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA)


def _label(img: np.ndarray, text: str, org: tuple[int, int] = (8, 22), scale: float = 0.6) -> None:
    import cv2

    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 3, y - th - 3), (x + tw + 3, y + base + 1), (0, 0, 0), -1)
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, WHITE, 1, cv2.LINE_AA)


def tint(img: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int] = MAGENTA, alpha: float = 0.45) -> np.ndarray:
    """``img`` with ``mask`` (nonzero) blended in ``colour``."""
    out = img.astype(np.float32)
    m = mask > 0
    out[m] = out[m] * (1 - alpha) + np.asarray(colour, np.float32) * alpha
    return out.astype(np.uint8)


def draw_scan(bev: np.ndarray, cal: BevCalibration, scan: ScanResult, every: int = 4) -> np.ndarray:
    """Rays on a BEV image: hits green with a red dot (every ray), free blue, unseen grey."""
    import cv2

    out = bev.copy()
    u0, v0 = cal.vehicle_px
    res = cal.resolution_m_per_px
    ok = np.isfinite(scan.ranges_m)
    r = np.where(ok, scan.ranges_m, 0.0)
    u = u0 - r * np.sin(scan.angles_rad) / res
    v = v0 - r * np.cos(scan.angles_rad) / res
    for i in range(0, len(r), every):
        if not ok[i]:
            continue
        col = GREEN if scan.status[i] == HIT else BLUE if scan.status[i] == FREE else GREY
        cv2.line(out, (int(round(u0)), int(round(v0))), (int(round(u[i])), int(round(v[i]))), col, 1, cv2.LINE_AA)
    for j in np.nonzero(scan.status == HIT)[0]:
        cv2.circle(out, (int(round(u[j])), int(round(v[j]))), 2, RED, -1, cv2.LINE_AA)
    return out


def overlay(frame: np.ndarray, pipe: Perception, mask: np.ndarray, scan: ScanResult) -> np.ndarray:
    """Camera frame with the grass mask | BEV of the frame with the mask, unseen cells and the rays."""
    import cv2

    full = np.zeros(frame.shape[:2], np.uint8)
    full[pipe.row0:pipe.row0 + mask.shape[0]] = mask
    left = tint(frame, full)
    cv2.line(left, (0, pipe.row0), (frame.shape[1] - 1, pipe.row0), YELLOW, 1)
    bev_col = pipe.bev(pipe.crop(frame), cv2.INTER_LINEAR, border=0)
    bev_mask = pipe.bev(mask)
    right = tint(bev_col, bev_mask == 255)
    right[~pipe.seen_bev] = (right[~pipe.seen_bev] * 0.3 + 60).astype(np.uint8)
    right = draw_scan(right, pipe.cal, scan)
    h = right.shape[0]
    left = _fit_height(left, h)
    _label(left, f"camera + grass mask (tau {pipe.grass.tau:g})")
    _label(right, "BEV + scan")
    return np.concatenate([left, right], axis=1)


def _grid_lines(cal: BevCalibration, max_x: float) -> list[np.ndarray]:
    """Ground grid polylines (metres) every 1 m: lines of constant x and of constant y."""
    bw, bh = cal.bev_size
    res = cal.resolution_m_per_px
    y_max = max(cal.vehicle_px[0], bw - cal.vehicle_px[0]) * res
    lines = []
    ys = np.linspace(-y_max, y_max, 200)
    for x in np.arange(1.0, max_x + 1e-9, 1.0):
        lines.append(np.stack([np.full_like(ys, x), ys], axis=1))
    xs = np.linspace(0.5, max_x, 200)
    for y in np.arange(-np.floor(y_max), np.floor(y_max) + 1e-9, 1.0):
        lines.append(np.stack([xs, np.full_like(xs, y)], axis=1))
    return lines


def preview(cal: BevCalibration, image: np.ndarray | None, image_pts: np.ndarray | None = None,
            ground_pts: np.ndarray | None = None) -> np.ndarray:
    """BEV of the image with a metric grid | the image with the ground grid projected on it."""
    import cv2

    w, h = cal.image_size
    img = image.copy() if image is not None else np.full((h, w, 3), 40, np.uint8)
    bw, bh = cal.bev_size
    whole = cal.model_copy(update={"max_range_m": float(np.hypot(bw, bh) * cal.resolution_m_per_px)})
    pipe = Perception(whole, w, h)  # the whole BEV, not only the scan's range
    bev = pipe.bev(pipe.crop(img), cv2.INTER_LINEAR, border=0)
    res = cal.resolution_m_per_px
    u0, v0 = cal.vehicle_px
    max_x = v0 * res
    for gl in _grid_lines(cal, max_x):
        x, y = gl[0]
        major = (abs(x - round(x)) < 1e-9 and round(x) % 5 == 0 and gl[0, 0] == gl[-1, 0]) or (
            gl[0, 1] == gl[-1, 1] and round(gl[0, 1]) % 5 == 0)
        col, thick = (YELLOW, 1) if major else ((90, 90, 90), 1)
        b = cal.ground_to_bev(gl)
        cv2.polylines(bev, [np.rint(b).astype(np.int32)], False, col, thick, cv2.LINE_AA)
        pim, front = cal.bev_to_image(b)
        inside = front & (pim[:, 1] > -h) & (pim[:, 1] < 2 * h) & (np.abs(pim[:, 0]) < 3 * w)
        if inside.sum() > 1:
            cv2.polylines(img, [np.rint(pim[inside]).astype(np.int32)], False, col, max(1, w // 640), cv2.LINE_AA)
    for xm in range(5, int(max_x) + 1, 5):
        _label(bev, f"{xm} m", (int(u0) + 4, int(v0 - xm / res) - 4), 0.45)
    cv2.drawMarker(bev, (int(round(u0)), int(round(v0))), RED, cv2.MARKER_TRIANGLE_UP, 12, 2)
    if image_pts is not None and ground_pts is not None:
        for (u, v), g in zip(image_pts, cal.ground_to_bev(ground_pts), strict=True):
            cv2.circle(img, (int(round(u)), int(round(v))), max(4, w // 200), RED, 2, cv2.LINE_AA)
            cv2.circle(bev, (int(round(g[0])), int(round(g[1]))), 4 if len(image_pts) <= 8 else 1, RED,
                       2 if len(image_pts) <= 8 else -1, cv2.LINE_AA)
    img = _fit_height(img, bh)
    _label(img, "camera + ground grid (1 m)")
    _label(bev, f"BEV {bw}x{bh} px, {res:g} m/px")
    return np.concatenate([img, bev], axis=1)


def sheet_row(frame: np.ndarray, pipe: Perception, tau: float, height: int = 240) -> np.ndarray:
    """One contact-sheet row: image | mask | BEV mask | scan, at ``tau``."""
    import cv2

    value = pipe.grass.value(pipe.crop(frame))
    mask = pipe.grass.clean(pipe.grass.threshold(value, tau))
    scan = pipe.scan_mask(mask, value, tau)
    full = np.zeros(frame.shape[:2], np.uint8)
    full[pipe.row0:pipe.row0 + mask.shape[0]] = mask
    bev_mask = pipe.bev(mask)
    bev_img = cv2.cvtColor(bev_mask, cv2.COLOR_GRAY2BGR)
    scan_img = draw_scan(tint(pipe.bev(pipe.crop(frame), cv2.INTER_LINEAR, border=0), bev_mask == 255),
                         pipe.cal, scan, every=6)
    tiles = [_fit_height(frame, height), _fit_height(cv2.cvtColor(full, cv2.COLOR_GRAY2BGR), height),
             _fit_height(bev_img, height), _fit_height(scan_img, height)]
    _label(tiles[0], f"tau {tau:g}")
    return np.concatenate(tiles, axis=1)


def contact_sheet(rows: list[np.ndarray]) -> np.ndarray:
    width = max(r.shape[1] for r in rows)
    padded = [np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0))) for r in rows]
    return np.concatenate(padded, axis=0)
