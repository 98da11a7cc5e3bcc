"""Synthetic camera frames of a kart track with exact ground truth, through a calibration.

Each image pixel is taken to the ground by :func:`~av4ev_cli.perception.ground_projection.pixel_ground`
(the calibration's homography, image -> BEV -> ground; the simulated camera uses the same), textured (grass outside the track edges, asphalt inside, optional brown grass patches, red-and-white
kerbs, white lines), lit (hard shadows, gain, gamma, colour cast), blurred by motion and given
sensor noise. The frame is rendered ``supersample`` times larger and reduced (area average), so the
far distance does not alias. The ground truth marks grass -- everything outside the edges, green
or brown -- at pixel centres; kerbs and lines are track.

Used by the tests (with the real textures from the track model) and by ``av4ev bench perception``
(with procedural textures, so the package needs no data files).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.perception.ground_projection import pixel_ground

SKY_BGR = (235.0, 200.0, 170.0)  # drawn where no ground is (above the horizon, beyond ground_projection.FAR_M)
MAX_RENDER_PIXELS = 3840 * 2160  # a 4K frame: the largest a render (and so bench perception) makes


@dataclass
class Scene:
    """What to draw. Lengths in metres on the ground from the reference point (x forward, y left)."""

    half_width_m: float = 2.5  # track edges at y = centre +- half_width_m
    curvature_1pm: float = 0.0  # track centre y = 0.5 * k * x^2 (0: straight)
    offset_m: float = 0.0  # centre line's y at x = 0
    kerbs: bool = False  # red/white stripes 0.4 m wide inside each edge
    white_lines: bool = False  # 0.12 m lines 0.7 m inside each edge and a dashed centre line
    brown_fraction: float = 0.0  # share of the grass that is dry/brown (patches)
    shadows: int = 0  # number of hard shadow blobs
    shadow_gain: float = 0.4
    gain: float = 1.0
    gamma: float = 1.0
    cast_bgr: tuple[float, float, float] = (1.0, 1.0, 1.0)
    motion_blur_px: int = 0  # horizontal blur kernel length at the output size
    noise_sigma: float = 0.0  # sensor noise, 0-255 units
    grass_m: float = 2.0  # ground metres covered by one grass texture tile
    asphalt_m: float = 4.0
    seed: int = 0
    # A checkerboard flat on the ground: (cols, rows) inner corners, square (m), origin x, y (m), yaw (deg);
    # the origin is the inner corner nearest the kart on the left (as homography.board_points expects).
    board: tuple[int, int, float, float, float, float] | None = None
    extra: dict = field(default_factory=dict)


def _wrap_blur(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of a tile that wraps around (blur a 3x3 tiling, keep the middle)."""
    import cv2

    h, w = a.shape[:2]
    big = cv2.GaussianBlur(np.tile(a, (3, 3)), (0, 0), sigma)
    return big[h:2 * h, w:2 * w]


def procedural_textures(seed: int = 0, size: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """(grass, asphalt) BGR uint8 tiles made of filtered noise, for when no texture files are at hand."""

    rng = np.random.default_rng(seed)
    n1 = _wrap_blur(rng.normal(0, 1, (size, size)).astype(np.float32), 1.5)
    n2 = _wrap_blur(rng.normal(0, 1, (size, size)).astype(np.float32), 6.0)
    n = n1 / (n1.std() + 1e-9) * 0.7 + n2 / (n2.std() + 1e-9) * 0.3
    grass = np.stack([45 + 12 * n, 150 + 35 * n, 120 + 30 * n], axis=2)
    a = rng.normal(0, 1, (size, size)).astype(np.float32)
    a = _wrap_blur(a, 0.8)
    a = a / (a.std() + 1e-9)
    asphalt = np.stack([125 + 18 * a, 124 + 18 * a, 122 + 18 * a], axis=2)
    return np.clip(grass, 0, 255).astype(np.uint8), np.clip(asphalt, 0, 255).astype(np.uint8)


def truth_mask(cal: BevCalibration, width: int, height: int, scene: Scene) -> np.ndarray:
    """Ground-truth grass mask (uint8 255 = grass) at pixel centres."""
    x, y, ground = pixel_ground(cal, width, height)
    return (ground & _is_grass(x, y, scene)).astype(np.uint8) * 255


def _centre(x: np.ndarray, scene: Scene) -> np.ndarray:
    return scene.offset_m + 0.5 * scene.curvature_1pm * x * x


def _is_grass(x: np.ndarray, y: np.ndarray, scene: Scene) -> np.ndarray:
    return np.abs(y - _centre(x, scene)) > scene.half_width_m


def _sample(tex: np.ndarray, x: np.ndarray, y: np.ndarray, metres: float) -> np.ndarray:
    import cv2

    th, tw = tex.shape[:2]
    mx = ((y / metres) % 1.0 * tw).astype(np.float32)
    my = ((x / metres) % 1.0 * th).astype(np.float32)
    return cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).astype(np.float32)


def _blobs(rng: np.random.Generator, x: np.ndarray, y: np.ndarray, cell_m: float) -> np.ndarray:
    """Smooth noise in 0..1 over the ground, about ``cell_m`` metres per blob."""
    import cv2

    n = 64
    field_ = _wrap_blur(rng.random((n, n)).astype(np.float32), 2.0)
    field_ = (field_ - field_.min()) / (np.ptp(field_) + 1e-9)
    span = n * cell_m / 4.0
    mx = ((y / span) % 1.0 * n).astype(np.float32)
    my = ((x / span) % 1.0 * n).astype(np.float32)
    return cv2.remap(field_, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def _ground_texture(xg: np.ndarray, yg: np.ndarray, ground: np.ndarray, is_grass: np.ndarray, grass: np.ndarray,
                    asphalt: np.ndarray, scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """Float BGR of the bare ground: asphalt inside the edges, grass (with its dry patches) outside."""
    img = _sample(asphalt, xg, yg, scene.asphalt_m)
    gtex = _sample(grass, xg, yg, scene.grass_m)
    if scene.brown_fraction > 0:
        b = _blobs(rng, xg, yg, 3.0)
        thr = np.quantile(b[ground & is_grass], 1.0 - scene.brown_fraction) if (ground & is_grass).any() else 2.0
        dry = (b >= thr)[..., None]
        lum = gtex.mean(axis=2, keepdims=True)
        brown = np.concatenate([0.55 * lum, 0.95 * lum, 1.05 * lum], axis=2) * 0.9 + gtex * 0.1
        gtex = np.where(dry, brown, gtex)
    return np.where(is_grass[..., None], gtex, img)


def _paint_track(img: np.ndarray, xg: np.ndarray, yg: np.ndarray, is_grass: np.ndarray, scene: Scene) -> np.ndarray:
    """The kerbs (0.4 m red/white, 1 m stripes) and white lines (0.12 m) over the asphalt."""
    lateral = np.abs(yg - _centre(xg, scene))
    if scene.kerbs:
        kerb = (~is_grass) & (lateral > scene.half_width_m - 0.4)
        stripe = (np.floor(xg / 1.0).astype(np.int64) % 2) == 0
        red = np.array([45.0, 40.0, 190.0], dtype=np.float32)
        white = np.array([225.0, 228.0, 230.0], dtype=np.float32)
        col = np.where(stripe[..., None], red, white)
        img = np.where(kerb[..., None], col * (0.85 + 0.15 * img / 128.0), img)
    if scene.white_lines:
        edge_line = np.abs(lateral - (scene.half_width_m - 0.7)) < 0.06
        centre_line = (lateral < 0.06) & ((np.floor(xg / 1.5).astype(np.int64) % 2) == 0)
        line = (edge_line | centre_line) & (~is_grass)
        img = np.where(line[..., None], np.float32(235.0) * (0.9 + 0.1 * img / 128.0), img)
    return img


def _cast_shadows(img: np.ndarray, xg: np.ndarray, yg: np.ndarray, scene: Scene,
                  rng: np.random.Generator) -> np.ndarray:
    """``scene.shadows`` hard elliptic shadows, 2-16 m ahead, up to 6 m to either side."""
    if not scene.shadows:
        return img
    shade = np.zeros(xg.shape, dtype=bool)
    for _ in range(scene.shadows):
        cx, cy = rng.uniform(2.0, 16.0), rng.uniform(-6.0, 6.0)
        ax, ay = rng.uniform(0.6, 2.5), rng.uniform(0.6, 3.0)
        shade |= ((xg - cx) / ax) ** 2 + ((yg - cy) / ay) ** 2 < 1.0
    tint = np.array([1.1, 1.0, 0.9], dtype=np.float32) * scene.shadow_gain
    return np.where(shade[..., None], img * tint, img)


def _lay_board(img: np.ndarray, xg: np.ndarray, yg: np.ndarray, ground: np.ndarray, scene: Scene) -> np.ndarray:
    """The checkerboard of ``scene.board`` flat on the ground, with a white rim of half a square."""
    if scene.board is None:
        return img
    cols, rows, sq, bx0, by0, yaw_deg = scene.board
    yaw = np.deg2rad(yaw_deg)
    dx, dy = xg - bx0, yg - by0
    along = (np.cos(yaw) * dx + np.sin(yaw) * dy) / sq  # board rows, away from the kart
    right = -(-np.sin(yaw) * dx + np.cos(yaw) * dy) / sq  # board columns, to the right
    on = (along > -1) & (along < rows) & (right > -1) & (right < cols) & ground
    black = ((np.floor(along) + np.floor(right)).astype(np.int64) % 2) == 0
    rim = (along > -1.5) & (along < rows + 0.5) & (right > -1.5) & (right < cols + 0.5) & ground & ~on
    img = np.where(rim[..., None], np.float32(230.0), img)
    return np.where((on & black)[..., None], np.float32(25.0), np.where((on & ~black)[..., None],
                                                                          np.float32(230.0), img))


def _through_the_lens(img: np.ndarray, width: int, height: int, scene: Scene, rng: np.random.Generator) -> np.ndarray:
    """The supersampled float image reduced to width x height (area average), then colour cast, gain,
    gamma, motion blur and sensor noise: the uint8 frame."""
    import cv2

    if img.shape[:2] != (height, width):
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    img = img * np.asarray(scene.cast_bgr, dtype=np.float32) * scene.gain
    if scene.gamma != 1.0:
        img = 255.0 * np.power(np.clip(img / 255.0, 0, 1), 1.0 / scene.gamma)
    if scene.motion_blur_px > 1:
        k = np.zeros((1, scene.motion_blur_px), np.float32) + 1.0 / scene.motion_blur_px
        img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)
    if scene.noise_sigma > 0:
        img = img + rng.normal(0.0, scene.noise_sigma, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render(cal: BevCalibration, width: int, height: int, grass: np.ndarray, asphalt: np.ndarray,
           scene: Scene | None = None, supersample: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """(BGR uint8 frame, ground-truth grass mask) of ``scene`` seen through ``cal`` at width x height
    (at most MAX_RENDER_PIXELS rendered, supersampling included: InputError ``frame``)."""
    scene = scene or Scene()
    rng = np.random.default_rng(scene.seed)  # drawn in this order: dry patches, shadows, noise
    s = max(1, int(supersample))
    check_render_size(width * s, height * s)
    xg, yg, ground = pixel_ground(cal, width * s, height * s)  # xg, yg: 0 off the ground
    is_grass = _is_grass(xg, yg, scene)
    img = _ground_texture(xg, yg, ground, is_grass, grass, asphalt, scene, rng)
    img = _paint_track(img, xg, yg, is_grass, scene)
    img = _cast_shadows(img, xg, yg, scene, rng)
    img = _lay_board(img, xg, yg, ground, scene)
    sky_t = np.clip((np.arange(height * s, dtype=np.float32) / (height * s))[:, None, None], 0, 1)
    sky = np.array(SKY_BGR, dtype=np.float32) * (0.9 + 0.1 * sky_t)
    img = np.where(ground[..., None], img, sky)
    return _through_the_lens(img, width, height, scene, rng), truth_mask(cal, width, height, scene)


def check_render_size(width: int, height: int) -> None:
    """InputError (``frame``) for a frame larger than a 4K camera's: a render holds tens of bytes a pixel
    (1.1 GB at 3840x2160)."""
    if width * height > MAX_RENDER_PIXELS:
        from av4ev_cli.errors import InputError

        raise InputError(f"at most {MAX_RENDER_PIXELS} pixels (3840x2160) can be rendered, got {width}x{height}",
                         "frame")


def load_texture(path: str) -> np.ndarray:
    """A texture file as BGR uint8 (for tests and the benchmark's ``--textures``)."""
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        from av4ev_cli.errors import InputError

        raise InputError("cannot read the image (missing or not an image)", path)
    return img
