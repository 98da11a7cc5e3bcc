"""Neighbour searches without a k-d tree: edge distances and close pairs against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import segment_distances, stadium_xy

from av4ev_cli.polyline import EdgeDistance, pairs_within


@pytest.mark.parametrize("closed", [True, False])
def test_edge_distance_is_exact(closed):
    rng = np.random.default_rng(5)
    s = np.sort(rng.uniform(0, 700, 300))
    edge = stadium_xy(s) + rng.normal(0, 0.3, (300, 2))
    pts = np.vstack([rng.uniform([-60, -60], [220, 60], (3000, 2)),  # around the track
                     rng.uniform([-2000, -2000], [2000, 2000], (40, 2))])  # far outside the grids
    got = EdgeDistance(edge, closed)(pts)
    np.testing.assert_allclose(got, segment_distances(pts, edge, closed), atol=1e-9)


def test_edge_distance_keeps_to_its_branch():
    """A figure-of-eight: with lap fractions, the crossing branch is not an edge."""
    t = np.linspace(0, 2 * np.pi, 800, endpoint=False)
    eight = np.column_stack([100 * np.sin(t), 60 * np.sin(2 * t)])
    frac = t / (2 * np.pi)
    q = eight + np.column_stack([np.zeros(800), np.full(800, 0.5)])
    near = EdgeDistance(eight, True)
    whole, own = near(q), near(q, frac)
    np.testing.assert_allclose(own, segment_distances(q, eight, True, frac), atol=1e-6)
    at_crossing = np.hypot(*eight.T) < 2.0
    assert np.all(whole[at_crossing] <= own[at_crossing] + 1e-12)
    assert np.all(own < 0.51)


def test_pairs_within_matches_brute_force():
    rng = np.random.default_rng(6)
    pts = rng.uniform(0, 50, (700, 2))
    got = pairs_within(pts, 2.5)
    d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).T)
    i, j = np.nonzero(np.triu(d <= 2.5, k=1))
    want = np.column_stack([i, j])
    np.testing.assert_array_equal(got, want[np.lexsort((want[:, 1], want[:, 0]))])
