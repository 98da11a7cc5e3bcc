"""The QP solver: banded KKT solves, the interior-point method against OSQP, and the fallback path."""

from __future__ import annotations

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from _helpers import check_inside, stadium_xy, vehicle

from av4ev_cli.errors import InputError
from av4ev_cli.raceline import ipm, mincurv, optimize
from av4ev_cli.raceline.banded import BandPattern
from av4ev_cli.raceline.preprocess import alpha_bounds, prepare
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import Track, load_track


def _cyclic_banded(n: int, bw: int, seed: int) -> sp.csr_matrix:
    rng = np.random.default_rng(seed)
    rows, cols = [], []
    for o in range(-bw, bw + 1):
        rows.append(np.arange(n))
        cols.append((np.arange(n) + o) % n)
    r, c = np.concatenate(rows), np.concatenate(cols)
    a = sp.csr_matrix((rng.normal(size=r.size), (r, c)), shape=(n, n))
    return (a + a.T + sp.identity(n) * 4 * bw).tocsr()  # symmetric, indefinite-free enough to be safe


@pytest.mark.parametrize("n,bw", [(40, 3), (301, 8)])
def test_banded_solve_with_wraparound_matches_dense(n, bw):
    K = _cyclic_banded(n, bw, n)
    coo = K.tocoo()
    pat = BandPattern(coo.row, coo.col, n)
    assert pat.kl == pat.ku == bw and pat.corner.size > 0
    uniq, summ, band, cr, cc = pat.summing(coo.row, coo.col)
    ab = np.zeros(pat.shape)
    ab.ravel()[uniq] = summ @ coo.data[band]
    corner = np.zeros((pat.corner.size,) * 2)
    np.add.at(corner, (cr, cc), coo.data[~band])
    rhs = np.random.default_rng(1).normal(size=n)
    x = pat.factor(ab, corner).solve(rhs)
    np.testing.assert_allclose(x, np.linalg.solve(K.toarray(), rhs), rtol=1e-9, atol=1e-10)


def _purdue_qp():
    """The one-shot QP of the shipped Purdue track (kart width), as the solver sees it."""
    tr = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    ref = prepare(tr, 1.0)
    lo, hi = alpha_bounds(ref, 0.55, 0.3)
    prob = mincurv._Problem.build(ref)
    d0 = prob.offsets(np.clip(np.zeros(len(lo)), lo, hi))
    J, k = prob.linearise(d0, full=False)
    return prob, J, k, lo, hi, d0


def test_interior_point_optimum_matches_osqp_run_alone():
    """Same QP, two solvers: OSQP from scratch at tight tolerance reaches the interior-point objective."""
    prob, J, k, lo, hi, d0 = _purdue_qp()
    res = ipm.BoxLSQ(J, prob.E, prob.F, prob.order).solve(k, lo, hi, d0)
    assert res.converged and res.iterations < 40
    a = prob.F @ res.x
    assert np.all(a >= lo - 1e-7) and np.all(a <= hi + 1e-7)
    assert np.abs(prob.E @ res.x).max() < 1e-8  # nodes stay on their normals
    solver = osqp.OSQP()
    solver.setup(sp.triu(J.T @ J, format="csc"), -(J.T @ k), sp.vstack([prob.E, prob.F], format="csc"),
                 np.concatenate([prob.zeros, lo]), np.concatenate([prob.zeros, hi]),
                 eps_abs=1e-8, eps_rel=1e-8, max_iter=400000, polishing=True, verbose=False)
    alone = solver.solve(raise_error=False)
    f_ipm = mincurv._qp_objective(prob, J, k, np.clip(a, lo, hi))
    f_osqp = mincurv._qp_objective(prob, J, k, np.clip(prob.F @ alone.x, lo, hi))
    assert f_ipm <= f_osqp * (1 + 1e-6)
    assert f_osqp <= f_ipm * (1 + 1e-3)


def test_osqp_confirms_every_qp_on_the_shipped_track():
    tr = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    res = optimize(tr, vehicle(width_m=1.1), 1.0, "mincurv-iter", 0.3)
    st = res.stats
    assert st.iterations >= 2 and st.osqp_checked == st.iterations and st.ipm_failed == 0
    assert st.osqp_iterations <= 10 * st.iterations  # warm-started at the optimum, OSQP stops at once


def _purdue() -> Track:
    return load_track(shipped_dir("tracks") / "purdue-gp.yaml")


def test_osqp_takes_over_when_the_interior_point_method_fails(monkeypatch):
    exact = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv", 0.3)
    monkeypatch.setattr(ipm, "MAX_ITER", 2)
    res = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv", 0.3)
    st = res.stats
    assert st.ipm_failed == 1 and st.osqp_checked == 0 and st.osqp_iterations > 25
    check_inside(_purdue(), res.line.xy_m, 0.55, 1e-3)
    f_exact = mincurv.true_objective(exact.ref, exact.alpha_m)
    assert f_exact * 0.98 <= mincurv.true_objective(res.ref, res.alpha_m) <= f_exact * 1.02


def test_osqp_in_slices_gives_the_answer_of_one_call(monkeypatch):
    """OSQP runs in short slices (so signals are handled); continuing warm, it ends where one call would."""
    monkeypatch.setattr(ipm, "MAX_ITER", 2)
    monkeypatch.setattr(mincurv, "OSQP_FIRST_SLICE_ITER", 10**6)
    one = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv", 0.3)
    monkeypatch.setattr(mincurv, "OSQP_FIRST_SLICE_ITER", 50)
    monkeypatch.setattr(mincurv, "OSQP_SLICE_S", 1e-9)  # every slice 50 iterations
    sliced = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv", 0.3)
    assert sliced.stats.osqp_iterations == one.stats.osqp_iterations > 90
    np.testing.assert_allclose(sliced.alpha_m, one.alpha_m, atol=1e-9)


def test_a_confirmation_that_does_not_end_is_reported_not_ground_at(monkeypatch):
    normal = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv-iter", 0.3)
    monkeypatch.setattr(mincurv, "CONFIRM_ITER", 0)  # no OSQP run can confirm now
    monkeypatch.setattr(mincurv, "CONFIRM_MAX_ITER", 40)
    res = optimize(_purdue(), vehicle(width_m=1.1), 1.0, "mincurv-iter", 0.3)
    st = res.stats
    assert st.osqp_checked == 0 and st.osqp_unconfirmed == st.iterations >= 2
    assert st.osqp_iterations <= 40 * st.iterations
    assert res.summary()["osqp_unconfirmed"] == st.iterations
    f = mincurv.true_objective(normal.ref, normal.alpha_m)
    assert mincurv.true_objective(res.ref, res.alpha_m) == pytest.approx(f, rel=1e-3)


@pytest.mark.parametrize("step_m,why", [(0.02, "1/20"), (0.049, "1/20")])
def test_a_step_finer_than_the_input_is_refused(step_m, why):
    with pytest.raises(InputError, match="too fine") as err:
        optimize(_purdue(), vehicle(width_m=1.1), step_m, "mincurv", 0.3)
    assert err.value.where == "step_m" and why in str(err.value) and "0.05 m" in str(err.value)
    assert optimize(_purdue(), vehicle(width_m=1.1), 3.0, "mincurv", 0.3).ref.step_m == pytest.approx(3.0, rel=0.01)


def test_a_step_that_would_take_too_long_is_refused():
    n = 100_000  # a 2 km circle surveyed every 0.13 m: 0.02 m would pass the spacing rule, not the node count
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.column_stack([318.0 * np.cos(th), 318.0 * np.sin(th)])
    tr = Track("dense", xy, np.full(n, 5.0), np.full(n, 5.0), True)
    with pytest.raises(InputError, match="too fine") as err:
        optimize(tr, vehicle(width_m=1.0), 0.02, "mincurv", 0.3)
    assert err.value.where == "step_m" and "nodes, at most" in str(err.value)


@pytest.mark.parametrize("kwargs,where", [({"method": "fast"}, "method"), ({"margin_m": -1.0}, "margin_m"),
                                          ({"max_speed_mps": 0.0}, "max_speed_mps"), ({"step_m": float("nan")},
                                                                                      "step_m")])
def test_bad_parameters_are_named(kwargs, where):
    args = {"step_m": 3.0, "method": "mincurv", "margin_m": 0.3, "max_speed_mps": None, **kwargs}
    with pytest.raises(InputError) as err:
        optimize(_purdue(), vehicle(width_m=1.1), **args)
    assert err.value.where == where and "--" not in str(err.value)


def test_open_track_has_no_wraparound_and_solves():
    s = np.linspace(0.0, 250.0, 251)
    xy = stadium_xy(s)
    tr = Track("open", xy, np.full(len(xy), 4.0), np.full(len(xy), 4.0), False)
    res = optimize(tr, vehicle(width_m=1.0), 1.0, "mincurv-iter", 0.3)
    assert res.stats.ipm_failed == 0
    check_inside(tr, res.line.xy_m, 0.5, 1e-3)
    assert res.line.kappa_sq_integral < res.centerline.kappa_sq_integral


def _big_circle(radius_m: float, step_m: float) -> Track:
    n = int(2 * np.pi * radius_m / step_m)
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.column_stack([radius_m * np.cos(th), radius_m * np.sin(th)])
    return Track("big circle", xy, np.full(n, 5.0), np.full(n, 5.0), True)


def test_osqp_alone_is_not_fooled_by_a_flat_objective(monkeypatch):
    """A 2 km circle: the QP objective is tiny and flat; OSQP alone must still reach the inner edge.

    (4 m steps: 1 s. Without the objective's scaling OSQP stops at the centre line after 5 iterations.)"""
    tr = _big_circle(2000.0, 4.0)
    monkeypatch.setattr(ipm, "MAX_ITER", 2)
    res = optimize(tr, vehicle(width_m=1.0), 4.0, "mincurv", 0.3)
    assert res.stats.ipm_failed == 1
    assert np.abs(res.alpha_m - (5.0 - 0.8)).max() < 0.01  # one-shot optimum: the inner (left) edge


@pytest.mark.parametrize("warm", ["centre line", "flipped multipliers"])
def test_confirmation_rejects_a_wrong_warm_start(warm):
    """OSQP started away from the optimum must not count as confirming it (it moves, or takes long)."""
    prob, J, k, lo, hi, d0 = _purdue_qp()
    good = ipm.BoxLSQ(J, prob.E, prob.F, prob.order).solve(k, lo, hi, d0)
    y = np.concatenate([good.nu, good.z_hi - good.z_lo])
    start = (d0, np.zeros_like(y)) if warm == "centre line" else (good.x, -y)
    res = mincurv._osqp(J, k, prob, lo, hi, start, mincurv.QPStats())
    moved = np.abs(np.clip(prob.F @ res.x, lo, hi) - np.clip(prob.F @ good.x, lo, hi)).max()
    assert res.info.iter > mincurv.CONFIRM_ITER or moved > mincurv.CONFIRM_TOL_M


@pytest.mark.parametrize("closed", [True, False])
def test_bounds_with_no_room_and_straight_lines(closed):
    """Nodes where the track is exactly as wide as the vehicle plus margins, and a straight open track."""
    if closed:
        th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
        xy = np.column_stack([50 * np.cos(th), 50 * np.sin(th)])
        w = np.full(400, 3.0)
        w[100:110] = 0.802  # half vehicle (0.5) + margin (0.3) + 2 mm: almost no room there
    else:
        xy = np.column_stack([np.linspace(0, 200, 201), np.zeros(201)])
        w = np.full(201, 0.802)
    tr = Track("tight", xy, w, w, closed)
    for method in ("mincurv", "mincurv-iter"):
        res = optimize(tr, vehicle(width_m=1.0), 1.0, method, 0.3)
        check_inside(tr, res.line.xy_m, 0.5, 1e-3)


def test_progress_is_reported_after_each_qp():
    calls: list[tuple[int, int]] = []
    res = optimize(_purdue(), vehicle(width_m=1.1), 2.0, "mincurv-iter", 0.3, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(i + 1, mincurv.MAX_ITER) for i in range(res.stats.iterations)]
    calls.clear()
    optimize(_purdue(), vehicle(width_m=1.1), 2.0, "mincurv", 0.3, progress=lambda d, n: calls.append((d, n)))
    assert calls == [(1, 1)]
