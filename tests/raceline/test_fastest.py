"""`fastest` and `shortest`: the lap-time search beats every line it compares, and the analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import check_inside, circle_track, stadium_xy

from av4ev_cli.raceline import DEFAULT_METHOD, METHODS, optimize
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import Track, load_track
from av4ev_cli.vehicle import load_vehicle

KART = load_vehicle(shipped_dir("calibrations") / "av4ev-gokart.yaml")
CAR = load_vehicle(shipped_dir("calibrations") / "race-car.yaml")
MINCURV_PURDUE_LAP_S = 81.88  # `mincurv` on purdue-gp with the kart (issue 13)


def _best_other(res):
    return min(c.lap_time_s for c in res.search.candidates)


def test_fastest_is_the_default_and_listed():
    assert DEFAULT_METHOD == "fastest"
    assert {"fastest", "shortest", "mincurv", "mincurv-iter"} <= set(METHODS)


@pytest.fixture(scope="module")
def purdue():
    tr = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    return tr, {m: optimize(tr, KART, None, m, 0.3) for m in ("fastest", "shortest")}


def test_purdue_default_beats_shortest_and_mincurv(purdue):
    tr, res = purdue
    fast, short = res["fastest"], res["shortest"]
    assert fast.line.lap_time_s <= short.line.lap_time_s
    assert fast.line.lap_time_s < MINCURV_PURDUE_LAP_S
    assert short.line.length_m < fast.line.length_m < fast.centerline.length_m
    js = fast.summary()
    assert js["method"] == "fastest"
    names = [c["method"] for c in js["candidates"]]
    assert {"centre line", "mincurv", "mincurv-iter", "shortest"} <= set(names)
    assert js["selected"] in names
    chosen = next(c for c in js["candidates"] if c["method"] == js["selected"])
    assert chosen["lap_time_s"] == pytest.approx(fast.line.lap_time_s, abs=1e-3)
    assert fast.line.lap_time_s <= _best_other(fast) + 1e-6
    mincurv = next(c for c in js["candidates"] if c["method"] == "mincurv")
    assert mincurv["lap_time_s"] == pytest.approx(MINCURV_PURDUE_LAP_S, abs=0.01)
    for r in (fast, short):
        check_inside(tr, r.line.xy_m, KART.width_m / 2 + 0.3, 1e-3)


def test_circle_gives_the_inner_edge():
    tr = circle_track(50.0, 5.0)
    inner = 50.0 - 5.0 + KART.width_m / 2 + 0.3
    for method in ("fastest", "shortest"):
        res = optimize(tr, KART, 1.0, method, 0.3)
        r = np.hypot(*res.line.xy_m.T)
        assert np.abs(r - inner).max() < 0.01, method
        assert res.line.lap_time_s < res.centerline.lap_time_s


def _stadium() -> Track:
    length = 2 * 100.0 + 2 * np.pi * 30.0
    s = np.arange(int(round(length))) * (length / round(length))
    xy = stadium_xy(s)
    return Track("stadium", xy, np.full(len(xy), 5.0), np.full(len(xy), 5.0), True)


def test_stadium_race_car_no_slower_than_the_others():
    tr = _stadium()
    fast = optimize(tr, CAR, 1.0, "fastest", 0.3)
    short = optimize(tr, CAR, 1.0, "shortest", 0.3)
    one = optimize(tr, CAR, 1.0, "mincurv", 0.3)
    lap = fast.line.lap_time_s
    assert lap <= fast.centerline.lap_time_s
    assert lap <= short.line.lap_time_s + 1e-6
    assert lap <= one.line.lap_time_s + 1e-6
    # the shortest line of a stadium is its inner edge round the bends
    bends = np.abs(short.ref.xy_m[:, 0] - 50.0) > 55.0
    centre = np.where(short.ref.xy_m[bends, 0] > 50.0, 100.0, 0.0)
    r = np.hypot(short.line.xy_m[bends, 0] - centre, short.line.xy_m[bends, 1])
    assert np.median(r) == pytest.approx(30.0 - 5.0 + CAR.width_m / 2 + 0.3, abs=0.05)
    check_inside(tr, fast.line.xy_m, CAR.width_m / 2 + 0.3, 1e-3)
