"""calibrate-bev's core (perception/bev_fit.py): a fit made into a calibration, its files and summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _scenes import calibration

from av4ev_cli.errors import InputError
from av4ev_cli.perception.bev_fit import BevLayout, Lens, calibration_from_fit, fit_source, fit_summary, write_files
from av4ev_cli.perception.calibration import load_calibration
from av4ev_cli.perception.homography import fit_homography

IMG = np.array([[58, 702], [712, 493], [1092, 493], [1666, 702]], dtype=float)
GND = np.array([[3.048, 2.6], [12.192, 2.6], [12.192, -2.4], [3.048, -2.4]])
LAYOUT = BevLayout((500, 700), 0.04, (250.0, 699.0), (0.2, 0.0), 20.0)


def _fit(img=IMG, gnd=GND, lens: Lens | None = None, layout: BevLayout = LAYOUT):
    return fit_homography(img, gnd, (1920, 1080), layout.vehicle_px, layout.resolution_m_per_px,
                          lens.camera_matrix() if lens else None, lens.distortion_array() if lens else None)


def test_the_shipped_pairs_make_the_shipped_calibration(tmp_path):
    fit = _fit()
    cal = calibration_from_fit("mine", fit_source(None, 4, fit.method, Path("cones.png")), (1920, 1080), LAYOUT,
                               fit, IMG, GND, None)
    assert np.allclose(cal.H, calibration().H, rtol=1e-6, atol=1e-9)
    assert cal.source == "av4ev calibrate-bev: point pairs, 4 pairs, exact fit, image cones.png"
    assert cal.image_points == [tuple(p) for p in IMG] and cal.intrinsics is None
    out, preview = tmp_path / "mine.yaml", tmp_path / "bev.png"
    write_files(cal, out, preview, None, IMG, GND)
    assert load_calibration(out).homography == cal.homography and preview.read_bytes().startswith(b"\x89PNG")
    s = fit_summary(cal, fit, 4, out, None)
    assert list(s) == ["homography", "rms_px", "rms_m", "image_size", "bev_size", "resolution_m_per_px", "vehicle_px",
                       "reference_offset_m", "n_points", "inliers", "method", "horizon_v", "output", "preview"]
    assert s["image_size"] == [1920, 1080] and s["reference_offset_m"] == [0.2, 0.0] and s["output"] == str(out)
    assert s["preview"] is None and s["inliers"] == 4 and s["horizon_v"] == pytest.approx(cal.horizon_v())


def test_a_lens_goes_into_the_file_and_many_pairs_do_not():
    lens = Lens(1000.0, 1000.0, 960.0, 540.0, (0.01, 0.0, 0.0, 0.0))
    assert lens.calibration_fields() == {"intrinsics": {"fx": 1000.0, "fy": 1000.0, "cx": 960.0, "cy": 540.0},
                                         "distortion": [0.01, 0.0, 0.0, 0.0]}
    fit = _fit(lens=lens)
    cal = calibration_from_fit("l", "s", (1920, 1080), LAYOUT, fit, IMG, GND, lens)
    assert cal.intrinsics is not None and cal.intrinsics.fx == 1000.0 and cal.distortion == [0.01, 0.0, 0.0, 0.0]
    img_many = np.repeat(IMG, 17, axis=0)  # 68 pairs: more than a file keeps
    cal = calibration_from_fit("many", "s", (1920, 1080), LAYOUT, fit, img_many, np.repeat(GND, 17, axis=0), None)
    assert cal.image_points is None and cal.ground_points is None
    assert fit_source("7x5", 35, "ransac", None) == "av4ev calibrate-bev: checkerboard 7x5, 35 pairs, ransac fit"


def test_a_bev_that_sees_no_ground_is_refused():
    tiny = BevLayout((10, 10), 0.04, (5.0, 9.0), (0.0, 0.0), 20.0)  # 0.4 m of BEV: the camera sees from 1.4 m
    with pytest.raises(InputError) as exc:
        calibration_from_fit("t", "s", (1920, 1080), tiny, _fit(layout=tiny), IMG, GND, None)
    assert exc.value.where == "calibration" and "no ground" in exc.value.detail
