"""Hard rendered test scenes from the real track textures (shared by the perception tests)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from av4ev_cli.perception.calibration import BevCalibration, load_calibration
from av4ev_cli.perception.render import Scene, load_texture, render

REPO = Path(__file__).resolve().parents[2]
CAL_FILE = REPO / "calibrations" / "oakd-bev.yaml"

# Each is hard in its own way; together they cover the list.
HARD: dict[str, Scene] = {
    "dim-blue-cast": Scene(gain=0.6, cast_bgr=(1.25, 1.0, 0.85), noise_sigma=3.0, seed=1),
    "bright-gamma": Scene(gain=1.35, gamma=1.4, kerbs=True, seed=2),
    "dark-gamma-warm": Scene(gamma=0.7, cast_bgr=(0.8, 0.95, 1.15), white_lines=True, seed=3),
    "hard-shadows": Scene(shadows=6, shadow_gain=0.35, kerbs=True, seed=4),
    "brown-patches": Scene(brown_fraction=0.35, white_lines=True, curvature_1pm=0.02, seed=5),
    "kerbs-lines-curve": Scene(kerbs=True, white_lines=True, curvature_1pm=-0.035, offset_m=0.4, seed=6),
    "motion-noise": Scene(motion_blur_px=7, noise_sigma=8.0, brown_fraction=0.2, seed=7),
    "everything": Scene(kerbs=True, white_lines=True, brown_fraction=0.25, shadows=4, gain=0.85, gamma=1.15,
                        cast_bgr=(1.1, 1.0, 0.92), motion_blur_px=5, noise_sigma=5.0, curvature_1pm=0.015,
                        seed=8),
}


def textures(shared: Path) -> tuple[np.ndarray, np.ndarray]:
    return (load_texture(str(shared / "textures" / "grass.png")),
            load_texture(str(shared / "textures" / "asphalt.jpg")))


@lru_cache(maxsize=1)
def calibration() -> BevCalibration:
    return load_calibration(CAL_FILE)


@lru_cache(maxsize=64)
def _render_cached(shared: str, name: str, width: int, height: int, supersample: int) -> tuple[np.ndarray, np.ndarray]:
    g, a = textures(Path(shared))
    return render(calibration(), width, height, g, a, HARD[name], supersample=supersample)


def frame(shared: Path, name: str, width: int = 640, height: int = 360, supersample: int = 2):
    """(BGR frame, truth mask) of a named hard scene (cached per session)."""
    f, m = _render_cached(str(shared), name, width, height, supersample)
    return f.copy(), m.copy()


def write_mcap(path, images, topic="/camera/image", fmt="png") -> None:
    """An MCAP log with foxglove.CompressedImage messages, as av4ev drive writes them."""
    import foxglove
    from foxglove.channels import CompressedImageChannel
    from foxglove.messages import CompressedImage

    ctx = foxglove.Context()
    writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=ctx)
    ch = CompressedImageChannel(topic, context=ctx)
    for i, img in enumerate(images):
        import cv2

        data = cv2.imencode(".png" if fmt == "png" else ".jpg", img)[1].tobytes()
        ch.log(CompressedImage(data=data, format=fmt, frame_id="oakd"), log_time=1_000_000 * (i + 1))
    writer.close()


def distort_frame(img: np.ndarray, k: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """What a lens with ``dist`` would have recorded of the ideal (undistorted) frame ``img``."""
    import cv2

    h, w = img.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    raw = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    und = cv2.undistortPoints(raw, k, dist, P=k).reshape(h, w, 2).astype(np.float32)
    return cv2.remap(img, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
