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


def test_a_weight_of_the_search_builds_no_race_nodes(monkeypatch, purdue):
    """The centre line's length rows are built once per search, and a line's race nodes once per reweighting."""
    from av4ev_cli.raceline import _offset_bounds, fastest, node_step_m
    from av4ev_cli.raceline.mincurv import QPStats
    from av4ev_cli.raceline.preprocess import prepare

    tr, _ = purdue
    ref = prepare(tr, node_step_m(tr, None))
    lo, hi = _offset_bounds(tr, ref, KART.width_m / 2, 0.3)[:2]
    comp = fastest.Compromise(ref, lo, hi)
    calls: list[int] = []
    real = fastest.race_nodes
    monkeypatch.setattr(fastest, "race_nodes", lambda r, a: calls.append(1) or real(r, a))
    jl, kl = comp.length_rows(comp.alpha_c)
    assert len(calls) == 1  # once, not twice
    stats = QPStats()
    for w in (0.0, 0.2287, 0.5):
        comp.solve(w, stats)
    assert len(calls) == 1 and stats.iterations == 3  # the golden-section weights build no race nodes
    cj, ck = comp._centre_rows
    assert (cj != jl).nnz == 0 and np.array_equal(ck, kl)


def test_the_search_is_unchanged_by_building_the_centre_rows_once(monkeypatch, purdue):
    """As before the rows were kept: every weight rebuilding them gives the same lines and laps (1e-9)."""
    from av4ev_cli.raceline import fastest

    tr, res = purdue

    class Rebuilding(fastest.Compromise):
        def solve(self, w, stats, alpha_ref=None):  # noqa: ANN001, ANN201
            self._centre_rows = self.length_rows(self.alpha_c)
            return super().solve(w, stats, alpha_ref)

    monkeypatch.setattr(fastest, "Compromise", Rebuilding)
    for method in ("fastest", "shortest"):
        old = optimize(tr, KART, None, method, 0.3)
        new = res[method]
        assert np.abs(old.alpha_m - new.alpha_m).max() <= 1e-9
        assert abs(old.line.lap_time_s - new.line.lap_time_s) <= 1e-9
        assert [c.method for c in old.search.candidates] == [c.method for c in new.search.candidates]
        assert [c.lap_time_s for c in old.search.candidates] == pytest.approx(
            [c.lap_time_s for c in new.search.candidates], abs=1e-9)
