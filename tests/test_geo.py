"""geo: round trips within 1 mm, projections agree within 0.3 % around Purdue, pyproj cross-check."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Transformer

from av4ev_cli.errors import InputError
from av4ev_cli.geo import (
    Origin,
    geodetic_to_local,
    local_to_geodetic,
    parse_origin,
    tum_psi_to_yaw,
    wrap_angle,
    yaw_to_tum_psi,
)

PURDUE = Origin(40.4377, -86.9444, 172.9)


def _grid(span_m: float = 500.0, n: int = 41):
    x, y = np.meshgrid(np.linspace(-span_m, span_m, n), np.linspace(-span_m, span_m, n))
    return x.ravel(), y.ravel(), np.zeros(x.size) + 3.0


@pytest.mark.parametrize("projection", ["enu", "equirectangular"])
def test_round_trip_within_1mm(projection):
    x, y, z = _grid()
    lat, lon, alt = local_to_geodetic(x, y, z, PURDUE, projection)
    x2, y2, z2 = geodetic_to_local(lat, lon, alt, PURDUE, projection)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3
    assert np.max(np.abs(z2 - z)) < 1e-3


def test_enu_matches_pyproj_ecef():
    """ENU via pymap3d against an independent ECEF rotation built on pyproj."""
    x, y, z = _grid()
    lat, lon, alt = local_to_geodetic(x, y, z, PURDUE, "enu")
    to_ecef = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    X, Y, Z = to_ecef.transform(lon, lat, alt)
    X0, Y0, Z0 = to_ecef.transform(PURDUE.lon_deg, PURDUE.lat_deg, PURDUE.alt_m)
    la, lo = math.radians(PURDUE.lat_deg), math.radians(PURDUE.lon_deg)
    dx, dy, dz = X - X0, Y - Y0, Z - Z0
    e = -math.sin(lo) * dx + math.cos(lo) * dy
    n = -math.sin(la) * math.cos(lo) * dx - math.sin(la) * math.sin(lo) * dy + math.cos(la) * dz
    assert np.max(np.hypot(e - x, n - y)) < 1e-3


def test_projections_differ_by_less_than_0p3_percent():
    x, y, z = _grid()
    lat, lon, alt = local_to_geodetic(x, y, z, PURDUE, "enu")
    xe, ye, _ = geodetic_to_local(lat, lon, alt, PURDUE, "equirectangular")
    r = np.hypot(x, y)
    m = r > 1.0
    rel = np.hypot(xe - x, ye - y)[m] / r[m]
    assert rel.max() < 0.003
    # a few decimetres across the track, not metres
    assert np.hypot(xe - x, ye - y)[r < 300].max() < 1.0


def test_equirectangular_is_the_papers_formula_about_the_origin():
    lat, lon = PURDUE.lat_deg + 0.001, PURDUE.lon_deg + 0.001
    x, y, _ = geodetic_to_local(lat, lon, PURDUE.alt_m, PURDUE, "equirectangular")
    r = 6371000.0
    assert float(x) == pytest.approx(r * math.cos(math.radians(PURDUE.lat_deg)) * math.radians(0.001), rel=1e-9)
    assert float(y) == pytest.approx(r * math.radians(0.001), rel=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(-80, 80), st.floats(-179, 179), st.floats(-2000, 2000), st.floats(-50, 50))
def test_round_trip_anywhere(lat0, lon0, dx, dy):
    o = Origin(lat0, lon0, 100.0)
    for proj in ("enu", "equirectangular"):
        lat, lon, alt = local_to_geodetic(dx, dy, 0.0, o, proj)
        x, y, _ = geodetic_to_local(lat, lon, alt, o, proj)
        assert abs(float(x) - dx) < 1e-3 and abs(float(y) - dy) < 1e-3


def test_tum_psi_convention():
    # east-bound (yaw 0) is psi = -pi/2; north-bound (yaw pi/2) is psi 0
    assert float(yaw_to_tum_psi(0.0)) == pytest.approx(-math.pi / 2)
    assert float(yaw_to_tum_psi(math.pi / 2)) == pytest.approx(0.0)
    yaws = np.linspace(-3, 3, 13)
    assert np.allclose(wrap_angle(tum_psi_to_yaw(yaw_to_tum_psi(yaws)) - yaws), 0.0, atol=1e-12)


@pytest.mark.parametrize("text", ["", "40.4", "a,b", "40,-86,1,2", "95,0", "0,200", "nan,0", "inf,1"])
def test_parse_origin_rejects(text):
    with pytest.raises(InputError) as e:
        parse_origin(text)
    assert str(e.value).startswith("origin: ") and "origin: origin" not in str(e.value)  # the core's own word
    with pytest.raises(InputError) as e:
        parse_origin(text, "--origin")
    assert str(e.value).startswith("--origin: ")


def test_parse_origin_accepts():
    assert parse_origin("40.4377,-86.9444") == Origin(40.4377, -86.9444, None)  # no ALT: unknown, not 0
    assert parse_origin(" 40.4377 , -86.9444 , 172.9 ").alt_m == 172.9


def test_unknown_projection():
    with pytest.raises(InputError):
        geodetic_to_local(40.0, -86.0, 0.0, PURDUE, "mercator")  # type: ignore[arg-type]
