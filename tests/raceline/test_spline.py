"""The race line's spline against scipy's own cubic splines (an independent implementation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from av4ev_cli.raceline.spline import bspline_maps, spline_derivatives


def _nodes(n: int, h: float) -> np.ndarray:
    t = np.arange(n) * h
    return np.column_stack([40 * np.cos(2 * np.pi * t / (n * h)) + 3 * np.sin(5 * t / 17),
                            25 * np.sin(2 * np.pi * t / (n * h)) + np.cos(t / 3)])


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize("n,h", [(12, 1.0), (97, 2.5), (400, 0.7)])
def test_derivatives_match_scipy(closed, n, h):
    xy = _nodes(n, h)
    t = np.arange(n) * h
    if closed:
        ref = CubicSpline(np.append(t, n * h), np.vstack([xy, xy[:1]]), bc_type="periodic")
    else:
        ref = CubicSpline(t, xy, bc_type="natural")
    d1, d2 = spline_derivatives(xy, h, closed)
    scale = np.abs(xy).max()
    np.testing.assert_allclose(d1, ref(t, 1), atol=1e-11 * scale)
    np.testing.assert_allclose(d2, ref(t, 2), atol=1e-11 * scale)
    maps = bspline_maps(n, h, closed)
    np.testing.assert_allclose(maps.S @ maps.control_points(xy), xy, atol=1e-11 * scale)


def test_too_few_nodes():
    with pytest.raises(ValueError):
        bspline_maps(3, 1.0, True)


@pytest.mark.parametrize("closed", [True, False])
def test_centre_line_fit_interpolates_like_scipy(closed):
    """Uneven knots (chord length): periodic / not-a-knot interpolation equals scipy's CubicSpline."""
    from av4ev_cli.raceline.spline import fit_param_spline

    rng = np.random.default_rng(3)
    th = np.sort(rng.uniform(0, 2 * np.pi, 60))
    pts = np.column_stack([30 * np.cos(th) + np.sin(3 * th), 20 * np.sin(th)])
    if closed:
        pts = np.vstack([pts, pts[:1]])
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    ref = CubicSpline(u, pts, bc_type="periodic" if closed else "not-a-knot")
    fit = fit_param_spline(u, pts, closed)
    uq = np.linspace(u[0], u[-1], 2001)
    np.testing.assert_allclose(fit(uq), ref(uq), atol=1e-10)
    np.testing.assert_allclose(fit(uq, der=1), ref(uq, 1), atol=1e-10)


@pytest.mark.parametrize("closed", [True, False])
def test_smoothing_fit_meets_its_residual_and_removes_noise(closed):
    from av4ev_cli.raceline.spline import fit_param_spline

    rng = np.random.default_rng(4)
    n, r, sigma = 400, 50.0, 0.05
    th = np.linspace(0, 2 * np.pi if closed else np.pi, n, endpoint=not closed)
    clean = np.column_stack([r * np.cos(th), r * np.sin(th)])
    noisy = clean + rng.normal(0, sigma, clean.shape)
    if closed:
        noisy = np.vstack([noisy, noisy[:1]])
        clean = np.vstack([clean, clean[:1]])
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(noisy, axis=0).T))])
    s = len(noisy) * sigma**2
    fit = fit_param_spline(u, noisy, closed, s=s)
    yy = noisy[:-1] if closed else noisy
    rss = float(np.sum((fit(u[: len(yy)]) - yy) ** 2))
    assert rss == pytest.approx(s, rel=2e-3)
    inner = slice(20, -20)  # the ends of an open fit are pulled by the noise
    err = np.hypot(*fit(u).T)[inner] - r
    assert np.sqrt(np.mean(err**2)) < 0.4 * sigma  # much closer to the circle than the points
