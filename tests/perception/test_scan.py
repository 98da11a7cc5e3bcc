"""The 361-ray scan: statuses, ranges against the rendered truth, and the vectorised caster
against a plain per-ray reference."""

from __future__ import annotations

import numpy as np
import pytest
from _scenes import calibration, textures
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.perception.pipeline import Perception
from av4ev_cli.perception.render import Scene, render
from av4ev_cli.perception.scan import FREE, HIT, UNSEEN, RayCaster, ray_angles_rad

RES = 0.04


def test_angles():
    a = np.rad2deg(ray_angles_rad())
    assert len(a) == 361 and a[0] == -90 and a[-1] == 90 and np.allclose(np.diff(a), 0.5) and a[180] == 0


def _edge_rays(pipe: Perception, half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """True range to the straight edges at +-half_width, and whether that point lies inside the seen
    part of the ray (after it enters, before it leaves)."""
    ca = pipe.caster
    a = ca.angles_rad
    with np.errstate(divide="ignore"):
        true = half_width / np.abs(np.sin(a))
    n = len(ca.r)
    r_in = ca.r[np.minimum(ca.entry, n - 1)]
    r_out = np.where(ca.exit < n, ca.r[np.minimum(ca.exit, n - 1)], np.inf)
    inside = ca.entered & (true > r_in) & (true < np.minimum(r_out, ca.max_range_m))
    return true, inside


@pytest.fixture(scope="module")
def straight_1080(shared_data_module):
    grass, asphalt = textures(shared_data_module)
    cal = calibration()
    frame, _ = render(cal, 1920, 1080, grass, asphalt, Scene(half_width_m=2.5, seed=11), supersample=2)
    return cal, frame


@pytest.fixture(scope="module")
def shared_data_module(shared_data):
    return shared_data


def test_straight_track_every_edge_ray_within_two_bev_pixels(straight_1080):
    """At the calibration's 1920x1080 every ray that meets an edge inside the seen area is a hit
    within 2 BEV pixels (0.08 m) of the true distance."""
    cal, frame = straight_1080
    pipe = Perception(cal, 1920, 1080)
    scan = pipe(frame)
    true, inside = _edge_rays(pipe, 2.5)
    assert inside.sum() > 120  # most of the rays the camera sees
    assert (scan.status[inside] == HIT).all()
    err_px = np.abs(scan.ranges_m[inside] - true[inside]) / RES
    assert err_px.max() <= 2.0, (np.rad2deg(scan.angles_rad[inside][err_px > 2]), err_px[err_px > 2])
    # Straight ahead the edges are beyond the 20 m range: free, at the maximum range.
    ahead = np.abs(np.rad2deg(scan.angles_rad)) < 5
    assert (scan.status[ahead] == FREE).all() and np.allclose(scan.ranges_m[ahead], cal.max_range_m)
    # Beside the camera's field of view the rays never enter the seen area.
    side = np.abs(np.rad2deg(scan.angles_rad)) > 60
    assert (scan.status[side] == UNSEEN).all() and np.isnan(scan.ranges_m[side]).all()


def test_straight_track_at_640x360_within_the_pixel_footprint(shared_data_module):
    """At a third of the resolution one image row covers several BEV pixels far away; the error
    stays within 2 BEV pixels plus the ground length of one image pixel along the ray."""
    grass, asphalt = textures(shared_data_module)
    cal = calibration()
    frame, _ = render(cal, 640, 360, grass, asphalt, Scene(half_width_m=2.5, seed=12), supersample=3)
    pipe = Perception(cal, 640, 360)
    scan = pipe(frame)
    true, inside = _edge_rays(pipe, 2.5)
    assert (scan.status[inside] == HIT).all()
    # ground footprint of one image pixel at the true edge point, along the ray
    a = scan.angles_rad[inside]
    pt = np.stack([true[inside] * np.cos(a), true[inside] * np.sin(a)], axis=1)
    sc = pipe.cal
    img, _ = sc.bev_to_image(sc.ground_to_bev(pt))
    up = sc.bev_to_ground(_apply(sc.H, img - [0.0, 1.0]))
    side = sc.bev_to_ground(_apply(sc.H, img + [1.0, 0.0]))
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    foot = np.maximum(np.abs(np.sum((up - pt) * d, axis=1)), np.abs(np.sum((side - pt) * d, axis=1)))
    err = np.abs(scan.ranges_m[inside] - true[inside])
    assert (err <= 2 * RES + foot).all()
    assert np.median(err) / RES < 1.0


def _apply(h, pts):
    p = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ h.T
    return p[:, :2] / p[:, 2:3]


def test_unseen_ray_range_is_where_it_leaves_the_view():
    """A wide BEV and a long range: side rays leave the camera's view before the maximum range."""
    cal = calibration().model_copy(update={"max_range_m": 27.0})
    pipe = Perception(cal, 640, 360)
    blank = np.zeros((pipe.row1 - pipe.row0, 640), np.uint8)
    scan = pipe.scan_mask(blank)
    ca = pipe.caster
    left = (scan.status == UNSEEN) & np.isfinite(scan.ranges_m)
    assert left.sum() > 20
    assert np.allclose(scan.ranges_m[left], ca.r[ca.exit[left]])
    assert (scan.ranges_m[left] < 27.0).all()
    # A ray is "free" only if it stays in view to the maximum range.
    assert (scan.status[scan.status != UNSEEN] == FREE).all()


def _reference_scan(seen: np.ndarray, grass: np.ndarray, r: np.ndarray, max_range: float):
    """Plain per-ray loop with the documented rules (status, range), no refinement."""
    status, ranges = [], []
    step = r[1] - r[0]
    for s_row, g_row in zip(seen, grass, strict=True):
        idx = np.nonzero(s_row)[0]
        if not len(idx):
            status.append(UNSEEN)
            ranges.append(np.nan)
            continue
        k = idx[0]
        entry = k
        while k < len(r) and s_row[k]:
            if g_row[k]:
                status.append(HIT)
                ranges.append(r[k] if k == entry else r[k] - step / 2)
                break
            k += 1
        else:
            if k >= len(r):
                status.append(FREE)
                ranges.append(max_range)
            else:
                status.append(UNSEEN)
                ranges.append(r[k])
    return np.array(status), np.array(ranges)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(3, 40), st.integers(1, 12))
def test_caster_matches_a_plain_loop(seed, n_s, n_rays):
    rng = np.random.default_rng(seed)
    r = np.arange(n_s) * 0.04
    seen = np.zeros((n_rays, n_s), bool)
    for i in range(n_rays):  # one seen stretch per ray (or none)
        if rng.random() < 0.8:
            a = int(rng.integers(0, n_s))
            b = int(rng.integers(a, n_s + 1))
            seen[i, a:b] = True
    grass = rng.random((n_rays, n_s)) < rng.uniform(0, 0.3)
    flat = np.arange(n_rays * n_s).reshape(n_rays, n_s)
    mask = np.where(grass, 255, 0).astype(np.uint8).ravel()
    caster = RayCaster(r, seen, flat, float(r[-1]), np.linspace(-1, 1, n_rays))
    got = caster(mask)
    st_ref, r_ref = _reference_scan(seen, grass, r, float(r[-1]))
    assert (got.status == st_ref).all()
    assert np.allclose(got.ranges_m, r_ref, equal_nan=True)


def test_json_of_a_scan():
    pipe = Perception(calibration(), 640, 360)
    scan = pipe.scan_mask(np.full((pipe.row1 - pipe.row0, 640), 255, np.uint8))
    j = scan.as_json()
    assert len(j["angles_rad"]) == len(j["ranges_m"]) == len(j["status"]) == 361
    assert j["ranges_m"][0] is None and j["status"][0] == "unseen"
    assert j["status"][180] == "hit" and abs(j["ranges_m"][180] - 1.44) < 0.05  # grass from the first seen cell


def test_lens_model_gives_the_same_scan_from_the_raw_frame(shared_data_module):
    """A frame through a distorting lens, scanned with the lens model, matches the ideal frame."""
    from _scenes import distort_frame

    from av4ev_cli.perception.calibration import BevCalibration

    grass, asphalt = textures(shared_data_module)
    cal = calibration().scaled(960, 540)
    ideal, _ = render(cal, 960, 540, grass, asphalt, Scene(seed=13, curvature_1pm=0.02), supersample=2)
    k = np.array([[721.1, 0, 471.7], [0, 720.5, 271.0], [0, 0, 1.0]])
    d = np.array([-0.12, 0.03, 0.0, 0.0])
    raw = distort_frame(ideal, k, d)
    lens = BevCalibration.model_validate({**cal.model_dump(), "distortion": d.tolist(),
                                          "intrinsics": {"fx": 721.1, "fy": 720.5, "cx": 471.7, "cy": 271.0}})
    a = Perception(cal, 960, 540)(ideal)
    b = Perception(lens, 960, 540)(raw)
    wrong = Perception(cal, 960, 540)(raw)
    both = (a.status == HIT) & (b.status == HIT)
    assert both.sum() > 100
    err = np.abs(a.ranges_m[both] - b.ranges_m[both]) / RES
    assert np.median(err) < 1.0 and np.percentile(err, 95) < 4.0
    w_both = (a.status == HIT) & (wrong.status == HIT)
    assert np.median(np.abs(a.ranges_m[w_both] - wrong.ranges_m[w_both]) / RES) > 2 * np.median(err)
