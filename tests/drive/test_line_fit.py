"""The race line against the track (issue 22 item 18): one check for ``drive`` (refuses) and ``preflight`` (a row),
now with the direction: a line driven against the track's way round does not fit."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO

from av4ev_cli.drive.line_fit import race_line_fit, refuse_misfit
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.errors import InputError
from av4ev_cli.preflight.run import raceline_check
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

TRACK = load_track(REPO / "tracks" / "purdue-gp.yaml")
HALF_M = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml").width_m / 2


def _reversed(xy: np.ndarray) -> np.ndarray:
    return np.concatenate([xy[:1], xy[:0:-1]])  # the same start point, the other way round


@pytest.mark.parametrize("name, xy, status, words", [
    ("centre", TRACK.xy_m, "PASS", "clearance"),
    ("reversed", _reversed(TRACK.xy_m), "FAIL", "against the track's direction"),
    ("moved 1e6 m", TRACK.xy_m + [1e6, 0.0], "FAIL", "outside"),
    ("moved 200 m", TRACK.xy_m + [200.0, 0.0], "FAIL", "outside"),
    ("open", TRACK.xy_m[: TRACK.n_points // 2], "FAIL", "open"),
])
def test_the_fit(name, xy, status, words):
    fit = race_line_fit(TRACK, xy, name != "open", HALF_M)
    assert fit.status == status and words in fit.detail, fit


def test_a_reversed_line_goes_back_about_a_lap_and_preflight_says_so():
    fit = race_line_fit(TRACK, _reversed(TRACK.xy_m), True, HALF_M)
    backwards_m = float(fit.detail.split("(")[1].split(" m")[0])
    assert backwards_m == pytest.approx(TRACK.length_m, rel=0.05)
    line = RaceLine(_reversed(TRACK.xy_m), np.full(TRACK.n_points, 3.0), True)
    vehicle = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    check = raceline_check(TRACK, line, vehicle)
    assert (check.status, check.value, check.hint) == ("FAIL", fit.detail, fit.hint) and "reverse" in check.hint


def test_a_line_near_an_edge_is_a_warning_not_a_refusal():
    near = TRACK.xy_m + TRACK.normals_left * (TRACK.w_left_m - HALF_M - 0.1)[:, None]
    assert race_line_fit(TRACK, near, True, HALF_M).status == "WARN"
    refuse_misfit(TRACK, near, True, HALF_M, "near.csv")  # taken
    with pytest.raises(InputError, match=r"^r\.csv: the race line does not fit the track: against"):
        refuse_misfit(TRACK, _reversed(TRACK.xy_m), True, HALF_M, "r.csv")
