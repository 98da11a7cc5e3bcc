"""Real tracks: the 25 TUM racetrack-database circuits with the race car, the shipped Purdue track with the kart."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _helpers import check_inside

from av4ev_cli.raceline import optimize
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import load_track
from av4ev_cli.track_import import import_tum_csv
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]
# a few in the default run: a long fast one, the figure-of-eight, folding hairpins, a short one;
# tests/benchmarks/test_raceline_sweep.py runs all 25 (pytest tests/benchmarks/test_raceline_sweep.py)
DEFAULT_TRACKS = ["Monza", "Suzuka", "Austin", "Norisring"]
CAR = load_vehicle(REPO / "calibrations" / "race-car.yaml")
KART = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")


def _tum_dir(shared_data: Path) -> Path:
    return shared_data / "tum-racetrack-database" / "tracks"


@pytest.mark.parametrize("name", DEFAULT_TRACKS)
def test_tum_track(shared_data, name):
    check_tum_track(shared_data, name)


def check_tum_track(shared_data: Path, name: str) -> None:
    track = import_tum_csv(_tum_dir(shared_data) / f"{name}.csv")
    one = optimize(track, CAR, 3.0, "mincurv", 0.3)
    it = optimize(track, CAR, 3.0, "mincurv-iter", 0.3)
    eight = name == "Suzuka"  # the one figure-of-eight: its bridge is not an edge
    for res in (one, it):
        clearance = check_inside(track, res.line.xy_m, CAR.width_m / 2, tol_m=0.0, figure_eight=eight)
        assert clearance > 0.29  # asked for 0.3 m
        assert res.min_margin_m == pytest.approx(clearance, abs=2e-3)
        assert res.line.lap_time_s < res.centerline.lap_time_s
        assert np.all(res.line.v_mps <= 80.0 + 1e-9)
    # the one-shot (linearised) line can beat the centre line on its own objective only; the iterative
    # one is judged on the true curvature
    assert it.line.kappa_sq_integral < it.centerline.kappa_sq_integral
    assert it.line.kappa_sq_integral <= one.line.kappa_sq_integral * (1 + 1e-3)


def test_purdue_gp_with_kart():
    track = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    one = optimize(track, KART, None, "mincurv", 0.3)
    it = optimize(track, KART, None, "mincurv-iter", 0.3)
    assert it.ref.step_m == pytest.approx(1.0, abs=0.01)
    for res in (one, it):
        clearance = check_inside(track, res.line.xy_m, KART.width_m / 2, tol_m=0.0)
        assert clearance > 0.2
        assert res.line.kappa_sq_integral < res.centerline.kappa_sq_integral
        assert np.all(res.line.v_mps <= KART.max_speed_mps + 1e-9)
    assert it.line.kappa_sq_integral <= one.line.kappa_sq_integral
    assert np.abs(it.line.kappa_radpm).max() < np.abs(it.centerline.kappa_radpm).max()


def test_purdue_2024_centerline_csv(shared_data):
    track = import_tum_csv(shared_data / "purdue" / "centerline_2024_with_width.csv")
    res = optimize(track, KART, None, "mincurv-iter", 0.3)
    check_inside(track, res.line.xy_m, KART.width_m / 2, tol_m=0.0)
    assert res.line.kappa_sq_integral < res.centerline.kappa_sq_integral
