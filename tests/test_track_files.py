"""Track and vehicle files: malformed input gives exit 2 and one line naming the field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.track import Track, load_track
from av4ev_cli.track_io import save_track, track_to_yaml, write_raceline
from av4ev_cli.vehicle import load_vehicle

GOOD_TRACK = """\
name: t
closed: true
centerline:
  - {x: 0, y: 0, w_right: 1.0, w_left: 1.0}
  - {x: 10, y: 0, w_right: 1.0, w_left: 1.0}
  - {x: 10, y: 10, w_right: 1.0, w_left: 1.0}
  - {x: 0, y: 10, w_right: 1.0, w_left: 1.0}
"""

# (description, file text, text that must appear in the one-line error)
BAD_TRACKS = [
    ("empty file", "", "empty"),
    ("only a comment", "# nothing\n", "empty"),
    ("invalid yaml", "name: [unclosed\n", "invalid YAML"),
    ("tab indentation", "name: t\n\tclosed: true\n", "invalid YAML"),
    ("top-level list", "- 1\n- 2\n", "mapping"),
    ("top-level scalar", "hello\n", "mapping"),
    ("missing centerline", "name: t\nclosed: true\n", "centerline: required field is missing"),
    ("missing name", GOOD_TRACK.replace("name: t\n", ""), "name: required field is missing"),
    ("missing closed", GOOD_TRACK.replace("closed: true\n", ""), "closed: required field is missing"),
    ("closed not bool", GOOD_TRACK.replace("closed: true", "closed: maybe"), "closed: must be true or false"),
    ("negative width", GOOD_TRACK.replace("w_left: 1.0}\n  - {x: 10, y: 10", "w_left: -1.0}\n  - {x: 10, y: 10", 1),
     "centerline[1].w_left: must be > 0, got -1.0"),
    ("zero width", GOOD_TRACK.replace("{x: 0, y: 10, w_right: 1.0", "{x: 0, y: 10, w_right: 0"),
     "centerline[3].w_right: must be > 0, got 0"),
    ("nan coordinate", GOOD_TRACK.replace("{x: 10, y: 0,", "{x: .nan, y: 0,"), "centerline[1].x: must be a finite number"),
    ("inf coordinate", GOOD_TRACK.replace("{x: 10, y: 10,", "{x: 10, y: .inf,"), "centerline[2].y: must be a finite number"),
    ("string coordinate", GOOD_TRACK.replace("{x: 10, y: 0,", "{x: ten, y: 0,"), "centerline[1].x: must be a number, got 'ten'"),
    ("bool coordinate", GOOD_TRACK.replace("{x: 10, y: 0,", "{x: true, y: 0,"), "centerline[1].x: must be a number"),
    ("missing y", GOOD_TRACK.replace("{x: 10, y: 0, ", "{x: 10, "), "centerline[1].y: required field is missing"),
    ("unknown key in point", GOOD_TRACK.replace("{x: 10, y: 0,", "{x: 10, y: 0, z: 3,"), "centerline[1].z: unknown field"),
    ("unknown top-level key", GOOD_TRACK + "colour: red\n", "colour: unknown field"),
    ("two points", "name: t\nclosed: false\ncenterline:\n  - {x: 0, y: 0, w_right: 1, w_left: 1}\n"
                   "  - {x: 1, y: 0, w_right: 1, w_left: 1}\n", "at least 3 points"),
    ("duplicate consecutive", GOOD_TRACK.replace("{x: 10, y: 10,", "{x: 10, y: 0,"), "centerline[2]: duplicate of point 1"),
    ("centerline not a list", "name: t\nclosed: true\ncenterline: 5\n", "centerline: must be a list"),
    ("point not a mapping", "name: t\nclosed: true\ncenterline: [1, 2, 3]\n", "centerline[0]: must be a mapping"),
    ("bad projection", GOOD_TRACK + "projection: mercator\n", "projection: must be one of"),
    ("origin latitude", GOOD_TRACK + "origin: {lat: 123, lon: 0}\n", "origin.lat: must be within [-90, 90] degrees, got 123.0"),
    ("origin missing lon", GOOD_TRACK + "origin: {lat: 40}\n", "origin.lon: required field is missing"),
    ("raceline negative speed", GOOD_TRACK + "raceline:\n  - {x: 0, y: 0, v: -1}\n  - {x: 1, y: 0, v: 1}\n"
                                "  - {x: 1, y: 1, v: 1}\n", "raceline[0].v: must be >= 0"),
    ("boundary wrong arity", GOOD_TRACK + "left:\n  - [0, 0, 0]\n  - [1, 0]\n  - [1, 1]\n", "left[0]"),
    ("empty name", GOOD_TRACK.replace("name: t", "name: ''"), "name:"),
    ("duplicate keys", GOOD_TRACK + "name: again\n", "invalid YAML"),
    ("sector past the lap", GOOD_TRACK + "sectors: [10, 45]\n",
     "sectors[1]: must lie on the lap, after the start/finish line and before it comes round again (0 < s < 40.0 m"),
    ("sectors out of order", GOOD_TRACK + "sectors: [20, 10]\n", "sectors[1]: the sector lines must increase"),
    ("sector at the line", GOOD_TRACK + "sectors: [0, 10]\n", "sectors[0]: must be > 0"),
    ("sector not a number", GOOD_TRACK + "sectors: [ten]\n", "sectors[0]: must be a number"),
    ("sectors not a list", GOOD_TRACK + "sectors: 10\n", "sectors: must be a list"),
]


@pytest.mark.parametrize("desc,text,expect", BAD_TRACKS, ids=[b[0] for b in BAD_TRACKS])
def test_bad_track_file_exit_2_one_line(cli, tmp_path, desc, text, expect):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    r = cli("track", "show", f)
    assert r.code == ExitStatus.USAGE, r.err
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert len(lines) == 1, r.err
    assert str(f) in lines[0]
    assert expect in lines[0], lines[0]
    assert "Traceback" not in r.err and r.out == ""


@pytest.mark.parametrize(
    "content",
    [b"\x00\x01\x02binary", b"\xff\xfe\xfa garbage", b"name: t\nclosed: true\ncenterline:\n  - {x: 0, y"],
    ids=["nul", "not-utf8", "truncated"],
)
def test_binary_and_truncated(cli, tmp_path, content):
    f = tmp_path / "bad.yaml"
    f.write_bytes(content)
    r = cli("track", "show", f)
    assert r.code == ExitStatus.USAGE and len(r.err.strip().splitlines()) == 1 and str(f) in r.err


def test_missing_file_and_folder(cli, tmp_path):
    r = cli("track", "show", tmp_path / "nope.yaml")
    assert r.code == ExitStatus.USAGE and "file not found" in r.err
    r = cli("track", "show", tmp_path)
    assert r.code == ExitStatus.USAGE and "not a file" in r.err


def test_closing_repeat_is_dropped(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text(GOOD_TRACK + "  - {x: 0, y: 0, w_right: 1.0, w_left: 1.0}\n")
    t = load_track(f)
    assert t.n_points == 4 and t.length_m == pytest.approx(40.0)


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    th = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    t = Track("ring", np.column_stack([30 * np.cos(th), 20 * np.sin(th)]), rng.uniform(1, 3, 50), rng.uniform(1, 3, 50),
              True, source="test", raceline=np.column_stack([29 * np.cos(th), 19 * np.sin(th), np.full(50, 4.0)]))
    f = tmp_path / "ring.yaml"
    save_track(t, f)
    t2 = load_track(f)
    assert t2.closed and t2.n_points == 50 and t2.name == "ring"
    assert np.allclose(t2.xy_m, t.xy_m, atol=1e-4) and np.allclose(t2.w_left_m, t.w_left_m, atol=1e-4)
    assert np.allclose(t2.raceline, t.raceline, atol=1e-4)
    assert track_to_yaml(t2) == f.read_text()  # second save is byte-identical


def test_sector_lines_round_trip_and_follow_the_track(cli, tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text(GOOD_TRACK + "sectors: [12.5, 30]  # metres along the centre line\n")
    t = load_track(f)
    assert t.sectors_m == (12.5, 30.0)
    save_track(t, tmp_path / "again.yaml")
    assert load_track(tmp_path / "again.yaml").sectors_m == (12.5, 30.0)
    assert t.reversed().sectors_m == (10.0, 27.5)  # 40 m lap driven the other way
    assert t.with_start_near(10, 0).sectors_m == (2.5, 20.0)  # the start moved 10 m on
    show = cli("track", "show", f, "--json").json()
    assert show["sectors_m"] == [12.5, 30.0]
    assert cli("track", "show", "purdue-gp", "--json").json()["sectors_m"] is None


def test_write_raceline_keeps_comments(tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text("# my notes about this track\n" + GOOD_TRACK.replace("closed: true", "closed: true  # loop"))
    write_raceline(f, np.array([[0.5, 0.5, 3.0], [9.5, 0.5, 4.0], [9.5, 9.5, 3.5]]))
    text = f.read_text()
    assert "# my notes about this track" in text and "# loop" in text
    t = load_track(f)
    assert t.raceline is not None and t.raceline.shape == (3, 3) and t.raceline[1, 2] == 4.0


GOOD_VEHICLE = (Path(__file__).resolve().parents[1] / "calibrations" / "av4ev-gokart.yaml").read_text()

BAD_VEHICLES = [
    ("missing wheelbase", GOOD_VEHICLE.replace("wheelbase_m: 1.04\n", ""), "wheelbase_m: required field is missing"),
    ("negative mass", GOOD_VEHICLE.replace("mass_kg: 120.0", "mass_kg: -5"), "mass_kg: must be > 0, got -5"),
    ("nan speed", GOOD_VEHICLE.replace("max_speed_mps: 5.0", "max_speed_mps: .nan"), "max_speed_mps: must be a finite"),
    ("steer limit 90", GOOD_VEHICLE.replace("max_steer_shaft_deg: 55.0", "max_steer_shaft_deg: 95"),
     "max_steer_shaft_deg: must be < 90"),
    ("string width", GOOD_VEHICLE.replace("width_m: 1.32", "width_m: wide"), "width_m: must be a number"),
    ("unknown key", GOOD_VEHICLE + "turbo: true\n", "turbo: unknown field"),
    ("bad actuator", GOOD_VEHICLE.replace("steer_lag_s: 0.08", "steer_lag_s: -1"), "actuators.steer_lag_s: must be >= 0"),
    ("track wider than kart", GOOD_VEHICLE.replace("track_width_m: 0.95", "track_width_m: 2.0"), "track_width_m"),
    ("ggv not increasing", GOOD_VEHICLE + "ggv:\n  - {v_mps: 2, ax_max_mps2: 1, ax_min_mps2: 1, ay_max_mps2: 1}\n"
     "  - {v_mps: 1, ax_max_mps2: 1, ax_min_mps2: 1, ay_max_mps2: 1}\n", "ggv"),
    ("camera not mapping", GOOD_VEHICLE.replace("camera:      # OAK-D mounting", "camera: 3\nold_camera:"), "camera: must be a mapping"),
]


@pytest.mark.parametrize("desc,text,expect", BAD_VEHICLES, ids=[b[0] for b in BAD_VEHICLES])
def test_bad_vehicle_file(tmp_path, desc, text, expect):
    f = tmp_path / "v.yaml"
    f.write_text(text)
    with pytest.raises(InputError) as e:
        load_vehicle(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and expect in msg, msg


def test_shipped_vehicle_values():
    v = load_vehicle(Path(__file__).resolve().parents[1] / "calibrations" / "av4ev-gokart.yaml")
    assert (v.wheelbase_m, v.track_width_m, v.width_m, v.length_m, v.mass_kg) == (1.04, 0.95, 1.32, 2.0, 120.0)
    assert v.max_steer_shaft_deg == 55.0 and math.degrees(v.max_wheel_angle_rad) == pytest.approx(27.5)
    assert v.max_speed_mps == 5.0 and v.max_lat_accel_mps2 == 3.0


_scalar = st.one_of(st.none(), st.booleans(), st.integers(-10, 10), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=5))
_value = st.recursive(_scalar, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.sampled_from(["x", "y", "w_left", "w_right", "name",
                                                                                    "closed", "centerline"]), c,
                                                                   max_size=4)), max_leaves=12)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=st.dictionaries(st.sampled_from(["name", "closed", "centerline", "origin", "left", "raceline", "source"]),
                           _value, max_size=5))
def test_hypothesis_documents_never_crash(tmp_path, doc):
    import json

    f = tmp_path / "h.yaml"
    f.write_text(json.dumps(doc, allow_nan=True).replace("NaN", ".nan").replace("-Infinity", "-.inf")
                 .replace("Infinity", ".inf"))
    try:
        load_track(f)
    except InputError as e:
        assert "\n" not in str(e) and str(f) in str(e)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300))
def test_hypothesis_bytes_never_crash(tmp_path, data):
    f = tmp_path / "b.yaml"
    f.write_bytes(data)
    try:
        load_track(f)
    except InputError as e:
        assert "\n" not in str(e)
