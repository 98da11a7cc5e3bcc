"""Building a run: the race line (``--raceline`` CSV, the track's own, or optimised now), the start
pose on the race line just past the start/finish line, and the simulator backend.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from av4ev_cli.drive.config import DriveConfig
from av4ev_cli.drive.pursuit import RaceLine, read_raceline_csv
from av4ev_cli.perception.calibration import BevCalibration
from av4ev_cli.sim.faults import Faults
from av4ev_cli.sim.kart import KartState
from av4ev_cli.track import Track
from av4ev_cli.vehicle import Vehicle


def race_line_for(track: Track, vehicle: Vehicle, path: Path | None, max_speed_mps: float) -> tuple[RaceLine, str]:
    """(race line, where it came from): the CSV, the track file's ``raceline``, or an optimisation."""
    if path is not None:
        return read_raceline_csv(Path(path), track.closed), str(path)
    if track.raceline is not None:
        return RaceLine.from_xyv(track.raceline, track.closed, "raceline"), "track"
    from av4ev_cli.raceline import optimize

    res = optimize(track, vehicle, max_speed_mps=max_speed_mps)
    return RaceLine.from_xyv(res.xyv(), track.closed, "raceline"), "optimised"


def start_pose(track: Track, line: RaceLine, offset_m: float) -> KartState:
    """Standing on the race line ``offset_m`` past the start/finish line, along the line."""
    s = track.s_m
    i = int(np.searchsorted(s, offset_m % track.length_m))
    i = min(i, track.n_points - 1)
    j = line.nearest(*track.xy_m[i])
    k = (j + 1) % line.n if line.closed else min(j + 1, line.n - 1)
    a, b = line.xy_m[j], line.xy_m[k]
    return KartState(float(a[0]), float(a[1]), math.atan2(b[1] - a[1], b[0] - a[0]))


def sim_backend(mode: str, track: Track, line: RaceLine, vehicle: Vehicle, cal: BevCalibration | None,
                cfg: DriveConfig, seed: int, faults: Faults):
    """The simulator backend for a mode (the camera only for reactive) and the perception pipeline."""
    from av4ev_cli.sim.backend import SimBackend

    camera = perception = None
    sc = cfg.sim
    if mode == "reactive":
        from av4ev_cli.perception.pipeline import Perception
        from av4ev_cli.sim.camera import SimCamera

        assert cal is not None
        camera = SimCamera(cal, track, sc.camera_width_px, sc.camera_height_px, sc.camera_noise_sigma, seed)
        perception = Perception(cal, sc.camera_width_px, sc.camera_height_px)
    backend = SimBackend(vehicle, start_pose(track, line, sc.start_offset_m), sc, seed, faults, camera)
    return backend, perception
