"""track import: TUM CSV, boundary surveys (the real Purdue RTK survey), waypoint CSV."""

from __future__ import annotations

import math

import numpy as np
import pytest

from av4ev_cli.errors import ExitStatus
from av4ev_cli.polyline import distance_to_polyline, signed_area
from av4ev_cli.track import load_track
from av4ev_cli.track_import import import_boundaries

PURDUE_ORIGIN = "40.437687525,-86.944410401,172.91"
FIRST_2024_WAYPOINT = "1.08306527200207,-2.60382792054552"


def test_tum_monza(cli, tmp_path, shared_data):
    out = tmp_path / "monza.yaml"
    r = cli("track", "import", "--tum", shared_data / "tum-racetrack-database/tracks/Monza.csv", "-o", out)
    assert r.code == ExitStatus.OK, r.err
    j = cli("track", "show", out, "--json").json()
    assert j["closed"] is True and j["has_origin"] is False
    assert 5700 < j["length_m"] < 5900
    assert j["n_points"] > 1000 and j["min_width_m"] > 5


def test_all_tum_tracks_import(tmp_path, shared_data):
    from av4ev_cli.track_import import import_tum_csv

    files = sorted((shared_data / "tum-racetrack-database/tracks").glob("*.csv"))
    assert len(files) == 25
    for f in files:
        t = import_tum_csv(f)
        assert t.closed and t.n_points > 100 and 1000 < t.length_m < 8000, f.name


def _purdue(cli, tmp_path, shared_data, *extra):
    d = shared_data / "purdue"
    out = tmp_path / "p.yaml"
    r = cli("track", "import", "--left", d / "boundary_left_rtk.csv", "--right", d / "boundary_right_rtk.csv",
            "--origin", PURDUE_ORIGIN, "-o", out, "--json", *extra)
    assert r.code == ExitStatus.OK, r.err
    return r, load_track(out)


def test_purdue_survey_import(cli, tmp_path, shared_data):
    r, t = _purdue(cli, tmp_path, shared_data, "--reverse", "--start", FIRST_2024_WAYPOINT)
    j = r.json()
    assert t.closed and abs(t.length_m - 434) / 434 < 0.05
    assert signed_area(t.xy_m) > 0  # counter-clockwise, as raced in 2024
    # the survey's outer edge ('left' file) is now on the kart's right
    assert signed_area(t.right_m) > 0 and abs(signed_area(t.right_m)) > abs(signed_area(t.left_m))
    # start/finish nearest the first 2024 waypoint
    assert math.hypot(*(t.xy_m[0] - np.array([1.083, -2.604]))) < 2.0
    # independent check: every centre point lies between the measured edges, widths match the distances
    dl, dr = distance_to_polyline(t.xy_m, t.left_m, True), distance_to_polyline(t.xy_m, t.right_m, True)
    assert np.all(np.abs(dl - dr) < 0.3)
    assert np.allclose(dl, t.w_left_m, atol=0.25) and np.allclose(dr, t.w_right_m, atol=0.25)
    assert t.width_m.min() > 4.5 and t.width_m.max() < 8
    # even spacing
    seg = t.segment_lengths_m
    assert seg.max() - seg.min() < 0.05
    # the survey's mess is reported
    text = " ".join(j["warnings"])
    assert "RTK FIX" in text and "gap" in text and "27.8 m" in text
    # the 2024 driven path stays on this track
    w = np.loadtxt(shared_data / "purdue/waypoints_2024_enu.csv", delimiter=",")
    assert distance_to_polyline(w[:, :2], t.xy_m, True).max() < t.width_m.min() / 2 + 1.0


def test_survey_order_does_not_matter(tmp_path, shared_data):
    d = shared_data / "purdue"
    left = d / "boundary_left_rtk.csv"
    right_rev = tmp_path / "right_reversed.csv"
    lines = (d / "boundary_right_rtk.csv").read_text().splitlines()
    right_rev.write_text("\n".join([lines[0]] + lines[1:][::-1]) + "\n")
    from av4ev_cli.geo import parse_origin

    o = parse_origin(PURDUE_ORIGIN)
    a, _ = import_boundaries(left, d / "boundary_right_rtk.csv", o)
    b, _ = import_boundaries(left, right_rev, o)
    assert abs(a.length_m - b.length_m) < 0.5
    assert distance_to_polyline(b.xy_m, a.xy_m, True).max() < 0.1
    # swapping the files swaps the driving direction
    c, _ = import_boundaries(d / "boundary_right_rtk.csv", left, o)
    assert np.sign(signed_area(c.xy_m)) == -np.sign(signed_area(a.xy_m))


def test_local_xy_surveys_uneven(tmp_path):
    """A ring of radius 20 m, half width 3 m; edges surveyed with different counts and a gap."""
    th_o = np.sort(np.random.default_rng(3).uniform(0, 2 * np.pi, 90))
    th_i = np.linspace(0, 2 * np.pi, 41, endpoint=False)
    th_i = th_i[(th_i < 1.0) | (th_i > 1.6)]  # a gap on the inner edge
    outer = np.column_stack([23 * np.cos(th_o), 23 * np.sin(th_o)])
    inner = np.column_stack([17 * np.cos(th_i), 17 * np.sin(th_i)])[::-1]  # opposite order
    fo, fi = tmp_path / "outer.csv", tmp_path / "inner.csv"
    np.savetxt(fo, outer, delimiter=",", header="x,y", comments="")
    np.savetxt(fi, inner, delimiter=",")
    t, warnings = import_boundaries(fi, fo, spacing_m=0.5)  # inner on the left: counter-clockwise
    assert t.closed and signed_area(t.xy_m) > 0
    r = np.hypot(t.xy_m[:, 0], t.xy_m[:, 1])
    assert np.abs(r - 20).max() < 0.15
    assert np.allclose(t.w_left_m, 3.0, atol=0.2) and np.allclose(t.w_right_m, 3.0, atol=0.2)
    assert t.length_m == pytest.approx(2 * np.pi * 20, rel=0.01)
    assert t.origin is None
    assert any("gap" in w for w in warnings)


def test_waypoints_import(cli, tmp_path, shared_data):
    out = tmp_path / "w.yaml"
    r = cli("track", "import", "--waypoints", shared_data / "purdue/waypoints_2024_enu.csv", "--half-width", 1.8,
            "--origin", PURDUE_ORIGIN, "-o", out, "--json")
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    t = load_track(out)
    assert t.closed and t.n_points == 383  # 384 rows, the last repeats the first
    assert np.allclose(t.width_m, 3.6) and t.origin is not None and t.raceline is not None
    assert j["length_m"] == pytest.approx(t.length_m, abs=1e-3) and 380 < j["length_m"] < 480


def test_reverse_and_start(cli, tmp_path, shared_data):
    src = shared_data / "purdue/waypoints_2024_enu.csv"
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert cli("track", "import", "--waypoints", src, "--half-width", 2, "-o", a).code == ExitStatus.OK
    assert cli("track", "import", "--waypoints", src, "--half-width", 2, "--reverse", "--start", "50,0", "-o", b).code == ExitStatus.OK
    ta, tb = load_track(a), load_track(b)
    assert np.sign(signed_area(ta.xy_m)) == -np.sign(signed_area(tb.xy_m))
    d = np.hypot(ta.xy_m[:, 0] - 50, ta.xy_m[:, 1])
    assert np.allclose(tb.xy_m[0], ta.xy_m[np.argmin(d)])


@pytest.mark.parametrize(
    "args,expect",
    [
        ([], "exactly one source"),
        (["--tum", "X", "--waypoints", "Y"], "exactly one source"),
        (["--waypoints", "W"], "--half-width"),
        (["--waypoints", "W", "--half-width", "-1"], "--half-width"),
        (["--left", "W"], "--right"),
        (["--tum", "W", "--origin", "91,0"], "--origin"),
        (["--tum", "W", "--start", "1"], "--start"),
        (["--tum", "W", "--projection", "utm"], "--projection"),
        (["--tum", "W", "--spacing", "abc"], "spacing"),
    ],
)
def test_bad_options(cli, tmp_path, args, expect):
    w = tmp_path / "w.csv"
    w.write_text("0,0,1,1\n10,0,1,1\n10,10,1,1\n")
    args = [str(w) if a in ("W", "X", "Y") else a for a in args]
    r = cli("track", "import", *args, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE, r.err
    assert len(r.err.strip().splitlines()) == 1 and expect in r.err, r.err


@pytest.mark.parametrize(
    "content,expect",
    [
        ("", "no data rows"),
        ("# x_m,y_m,w_tr_right_m,w_tr_left_m\n", "no data rows"),
        ("0,0,1,1\n1,0,1\n", ":2: expected 4 columns"),
        ("0,0,1,1\n1,zero,1,1\n", ":2: column 2: expected a number, got 'zero'"),
        ("0,0,1,1\n1,nan,1,1\n", "finite"),
        ("0,0,1,1\n1,0,-1,1\n2,2,1,1\n", "widths must be > 0"),
        ("0,0,1,1\n0,0,1,1\n", "at least 3"),
    ],
)
def test_bad_tum_csv(cli, tmp_path, content, expect):
    f = tmp_path / "t.csv"
    f.write_text(content)
    r = cli("track", "import", "--tum", f, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and expect in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert not (tmp_path / "o.yaml").exists()


def test_binary_csv(cli, tmp_path):
    f = tmp_path / "t.csv"
    f.write_bytes(bytes(range(256)) * 10)
    r = cli("track", "import", "--tum", f, "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and "binary" in r.err


def test_survey_header_without_coordinates(cli, tmp_path, shared_data):
    f = tmp_path / "s.csv"
    f.write_text("Name,Description\n1,a\n2,b\n")
    r = cli("track", "import", "--left", f, "--right", shared_data / "purdue/boundary_right_rtk.csv", "-o", tmp_path / "o.yaml")
    assert r.code == ExitStatus.USAGE and "Latitude/Longitude" in r.err


def test_open_track_refuses_gnss_without_origin(tmp_path, shared_data):
    from av4ev_cli.errors import InputError
    from av4ev_cli.track_import import import_tum_csv

    t = import_tum_csv(shared_data / "tum-racetrack-database/tracks/Spa.csv")
    with pytest.raises(InputError, match="no origin"):
        t.require_origin("recording from GNSS")


def test_output_folder_missing(cli, tmp_path, shared_data):
    r = cli("track", "import", "--tum", shared_data / "tum-racetrack-database/tracks/Spa.csv", "-o",
            tmp_path / "no" / "such" / "x.yaml")
    assert r.code == ExitStatus.USAGE and "does not exist" in r.err


def test_shipped_purdue_gp(cli):
    j = cli("track", "show", "purdue-gp", "--json").json()
    assert j["closed"] is True and abs(j["length_m"] - 434) / 434 < 0.05 and j["has_origin"] is True
    assert j["license"] and "Apache" in j["license"]


def test_track_show_plot(cli, tmp_path):
    png = tmp_path / "p.png"
    r = cli("track", "show", "purdue-gp", "--plot", png)
    assert r.code == ExitStatus.OK and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_track_list(cli, tmp_path):
    (tmp_path / "tracks").mkdir()
    (tmp_path / "tracks" / "purdue-gp.yaml").write_text("name: local\n")
    j = cli("track", "list", "--json").json()
    rows = {(r["name"], r["where"]): r for r in j["tracks"]}
    assert ("purdue-gp", "local") in rows and rows[("purdue-gp", "shipped")]["shadowed"] is True


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=6),
                  st.sampled_from(["", "FIX", "FLOAT", "40.43", "-86.94"]))
_rows = st.lists(st.lists(_cell, min_size=0, max_size=6).map(",".join), max_size=12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(left=_rows, header=st.sampled_from(["", "Latitude,Longitude\n", "x,y\n", "Name,Longitude,Latitude,Solution status\n"]))
def test_hypothesis_surveys_never_crash(cli, tmp_path, shared_data, left, header):
    f = tmp_path / "l.csv"
    f.write_text(header + "\n".join(left))
    r = cli("track", "import", "--left", f, "--right", shared_data / "purdue/boundary_right_rtk.csv", "-o",
            tmp_path / "o.yaml", "--force")
    assert r.code in (ExitStatus.OK, ExitStatus.USAGE), r.err
    if r.code == ExitStatus.USAGE:
        assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=400))
def test_hypothesis_waypoint_bytes_never_crash(cli, tmp_path, data):
    f = tmp_path / "w.csv"
    f.write_bytes(data)
    r = cli("track", "import", "--waypoints", f, "--half-width", 1, "-o", tmp_path / "o.yaml", "--force")
    assert r.code in (ExitStatus.OK, ExitStatus.USAGE) and "Traceback" not in r.err


@pytest.mark.parametrize("closed", [True, False])
def test_points_closer_than_the_file_resolution_do_not_make_an_unloadable_file(tmp_path, closed):
    """Waypoints 0.03 mm apart used to import and save, then fail to load (both round to one point)."""
    from av4ev_cli.track_import import import_waypoints
    from av4ev_cli.track_io import save_track

    src = tmp_path / "wp.csv"
    src.write_text("0,0\n10,0\n10.00003,0\n10,10\n0,10\n" + ("0,0.00005\n" if closed else ""))
    t, warnings = import_waypoints(src, 1.8, closed=closed)
    assert t.n_points == 4 and any("repeated waypoint" in w for w in warnings)
    save_track(t, tmp_path / "wp.yaml")
    assert load_track(tmp_path / "wp.yaml").n_points == 4
