"""Frames per second of the perception pipeline (grass mask -> BEV -> 361-ray scan) on one core.

Run: /work/venv/bin/python tests/benchmarks/bench_perception.py [--frames N] [--repeat R] [--threads T]
Renders hard scenes (kerbs, lines, brown grass, shadows, blur, noise) from the real track textures
(../shared/data/textures; procedural ones if absent) through the shipped calibration, and prints,
for 640x360 and 1280x720, the best of R runs: frames/s of the scan pipeline (what the driving loop
runs) over the whole run and from the median frame time (less disturbed by other processes),
frames/s with the full 500x700 BEV image warped as well, and the median ms of each stage.
Target: >= 500 frames/s at 640x360 on one core. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.perception.pipeline import Perception
from av4ev_cli.perception.render import Scene, load_texture, procedural_textures, render

HERE = Path(__file__).resolve()
REPO = HERE.parents[2]
TEXTURES = next((p for p in (REPO.parent / "shared/data/textures", REPO.parents[1] / "shared/data/textures",
                             Path("/work/shared/data/textures")) if (p / "grass.png").is_file()), None)
SIZES = ((640, 360), (1280, 720))


def scenes() -> list[Scene]:
    return [Scene(kerbs=True, white_lines=True, brown_fraction=0.25, shadows=4, curvature_1pm=k, gain=g,
                  noise_sigma=4.0, motion_blur_px=3, seed=i)
            for i, (k, g) in enumerate(((0.0, 1.0), (0.03, 0.8), (-0.03, 1.2), (0.015, 0.9)))]


def bench(pipe: Perception, frames: list[np.ndarray], n: int) -> tuple[float, float, dict[str, float]]:
    ms: dict[str, float] = {}
    stages: dict[str, list[float]] = {}
    for i in range(50):
        pipe(frames[i % len(frames)])
    per = np.empty(n)
    t0 = time.perf_counter()
    for i in range(n):
        t1 = time.perf_counter()
        pipe(frames[i % len(frames)])
        per[i] = time.perf_counter() - t1
    fps = n / (time.perf_counter() - t0)
    ms["median_frame"] = float(np.median(per) * 1e3)
    t0 = time.perf_counter()
    for i in range(n):
        res, _ = pipe.run(frames[i % len(frames)], with_bev=True)
        for k, v in res.stage_ms.items():
            stages.setdefault(k, []).append(v)
    fps_bev = n / (time.perf_counter() - t0)
    ms.update({k: float(np.median(v)) for k, v in stages.items()})
    return fps, fps_bev, ms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1 = one core, as the target)")
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    cal = load_calibration(REPO / "calibrations" / "oakd-bev.yaml")
    if TEXTURES is not None:
        grass, asphalt = load_texture(str(TEXTURES / "grass.png")), load_texture(str(TEXTURES / "asphalt.jpg"))
        src = str(TEXTURES)
    else:
        grass, asphalt = procedural_textures()
        src = "procedural"
    print(f"perception pipeline, {a.threads} OpenCV thread(s), textures: {src}, best of {a.repeat} x {a.frames} "
          "frames")
    for w, h in SIZES:
        frames = [render(cal, w, h, grass, asphalt, s, supersample=1)[0] for s in scenes()]
        pipe = Perception(cal, w, h)
        best = max((bench(pipe, frames, a.frames) for _ in range(a.repeat)), key=lambda r: r[0])
        fps, fps_bev, ms = best
        med = ms.pop("median_frame")
        stages = "  ".join(f"{k} {v:.3f}" for k, v in ms.items())
        print(f"{w}x{h}: {fps:7.0f} frames/s ({1e3 / fps:.3f} ms; median frame {med:.3f} ms = {1e3 / med:.0f}/s)   "
              f"with the BEV image: {fps_bev:6.0f} frames/s   "
              f"stage ms: {stages}   rows {pipe.row0}-{pipe.row1}, {pipe.caster.n_samples} ray samples")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
