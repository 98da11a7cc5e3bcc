"""``av4ev bench``: time a pipeline on this machine (``av4ev bench perception``)."""

from __future__ import annotations

from pathlib import Path

import typer

from av4ev_cli import parse
from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, as_flags
from av4ev_cli.cli.perceive_cmd import CALIBRATION, open_calibration
from av4ev_cli.errors import InputError

app = typer.Typer(help="Time a pipeline on this machine.", no_args_is_help=True)


def time_pipeline(pipe, frames: list, n: int) -> tuple[float, dict[str, float], float, float]:  # noqa: ANN001
    """(frames/s of the scan pipeline, median stage ms, frames/s with the BEV image warped too,
    frames/s from the median frame time, which other processes on the machine disturb less)."""
    import time

    import numpy as np

    for i in range(min(20, n)):
        pipe(frames[i % len(frames)])
    per = np.empty(n)
    t0 = time.perf_counter()
    for i in range(n):
        t1 = time.perf_counter()
        pipe(frames[i % len(frames)])
        per[i] = time.perf_counter() - t1
    fps = n / (time.perf_counter() - t0)
    stages: dict[str, list[float]] = {}
    t0 = time.perf_counter()
    for i in range(n):
        res, _ = pipe.run(frames[i % len(frames)], with_bev=True)
        for k, v in res.stage_ms.items():
            stages.setdefault(k, []).append(v)
    fps_bev = n / (time.perf_counter() - t0)
    return fps, {k: float(np.median(v)) for k, v in stages.items()}, fps_bev, float(1.0 / np.median(per))


@app.command("perception")
def bench_perception(
    size: str = typer.Option("640x360", "--size", metavar="WxH", help="Frame size to time."),
    frames: int = typer.Option(500, "--frames", metavar="N", help="Frames to time."),
    calibration: str = CALIBRATION,
    textures: Path = typer.Option(None, "--textures", metavar="DIR", file_okay=False,
                                  help="Folder with grass.png and asphalt.jpg (default: procedural textures)."),
    threads: int = typer.Option(1, "--threads", metavar="N", help="OpenCV threads (1: one core, as the target)."),
    json_out: bool = JSON,
) -> None:
    """Render a hard test scene and time the perception pipeline, whole and per stage.

    Example: av4ev bench perception --size 640x360 --frames 1000
    """
    import cv2

    from av4ev_cli.perception.pipeline import Perception
    from av4ev_cli.perception.render import Scene, check_render_size, load_texture, procedural_textures, render

    env = get_env()
    w, h = parse.size(size, "--size")
    with as_flags({"frame": "--size"}):
        check_render_size(w, h)
    if frames < 1 or frames > 10_000_000:
        raise InputError(f"expected 1 to 10000000 frames, got {frames}", "--frames")
    if threads < 1:
        raise InputError(f"must be at least 1, got {threads}", "--threads")
    cal = open_calibration(calibration)
    if textures is not None:
        grass = load_texture(str(textures / "grass.png"))
        asphalt = load_texture(str(textures / "asphalt.jpg"))
    else:
        grass, asphalt = procedural_textures()
    old = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        with env.status("rendering the test scenes..."), as_flags({"image_size": "--size", "frame": "--size"}):
            scenes = [Scene(kerbs=True, white_lines=True, brown_fraction=0.2, shadows=3, curvature_1pm=k,
                            gain=g, noise_sigma=3.0, motion_blur_px=3, seed=i)
                      for i, (k, g) in enumerate(((0.0, 1.0), (0.03, 0.8), (-0.03, 1.2), (0.01, 0.9)))]
            imgs = [render(cal, w, h, grass, asphalt, s, supersample=1)[0] for s in scenes]
            pipe = Perception(cal, w, h)
        with env.status(f"timing {frames} frames at {w}x{h}..."):
            fps, stage_ms, fps_bev, fps_median = time_pipeline(pipe, imgs, frames)
    finally:
        cv2.setNumThreads(old)
    out = {"fps": round(fps, 1), "fps_median_frame": round(fps_median, 1), "fps_with_bev_image": round(fps_bev, 1), "size": [w, h], "frames": frames,
           "threads": threads, "stage_ms": {k: round(v, 4) for k, v in stage_ms.items()},
           "rows": [pipe.row0, pipe.row1], "samples": pipe.caster.n_samples}
    if json_out:
        env.print_json(out)
        return
    env.info(f"{w}x{h}, {frames} frames, {threads} thread(s): {fps:.0f} frames/s "
             f"({1e3 / fps:.3f} ms a frame; {fps_median:.0f} frames/s from the median frame time); "
             f"{fps_bev:.0f} frames/s with the BEV image warped too")
    env.info("median per stage: " + ", ".join(f"{k} {v:.3f} ms" for k, v in stage_ms.items()))
    env.info(f"rows {pipe.row0}-{pipe.row1} of {h} used; {pipe.caster.n_samples} ray samples a frame")
