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
