"""Issue 8 part 8 and issue 9 items of ``av4ev track`` and ``optimize-raceline``: the README example in a
fresh folder, YAML floats, open TUM stretches, the speed cap, ``track check``, JSON keys, boundaries,
choices listed in --help, and ``--crs``."""

from __future__ import annotations

import numpy as np
import pytest

from av4ev_cli.errors import ExitStatus
from av4ev_cli.track import load_track

GOOD = "name: t\nclosed: true\ncenterline:\n" + "".join(
    f"  - {{x: {30 * np.cos(t):.4f}, y: {30 * np.sin(t):.4f}, w_right: 3.0, w_left: 3.0}}\n"
    for t in np.linspace(0, 2 * np.pi, 60, endpoint=False))


def test_readme_import_example_in_a_fresh_folder(cli, tmp_path, shared_data, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "Monza.csv").write_bytes((shared_data / "tum-racetrack-database/tracks/Monza.csv").read_bytes())
    res = cli("track", "import", "--tum", "Monza.csv", "-o", "tracks/monza.yaml")
    assert res.code == ExitStatus.OK, res.err
    assert load_track(tmp_path / "tracks" / "monza.yaml").n_points > 1000
    # only that one level, and only for tracks/
    res = cli("track", "import", "--tum", "Monza.csv", "-o", "other/monza.yaml")
    assert res.code == ExitStatus.USAGE and "does not exist" in res.err and not (tmp_path / "other").exists()


def test_exponent_floats_without_a_dot(cli, tmp_path):
    f = tmp_path / "t.yaml"
    f.write_text(GOOD.replace("y: 0.0000,", "y: 1e-05,", 1).replace("w_left: 3.0}", "w_left: 3E+0}", 1))
    assert "1e-05" in f.read_text()
    res = cli("track", "show", f, "--json")
    assert res.code == ExitStatus.OK, res.err
    assert load_track(f).xy_m[0, 1] == pytest.approx(1e-05)


def test_open_tum_stretch_warns_and_imports_open(cli, tmp_path, shared_data):
    rows = (shared_data / "tum-racetrack-database/tracks/Monza.csv").read_text().splitlines()
    part = tmp_path / "part.csv"
    part.write_text("\n".join(rows[:51]) + "\n")
    res = cli("track", "import", "--tum", part, "-o", tmp_path / "a.yaml", "--json")
    assert res.code == ExitStatus.OK, res.err
    js = res.json()
    assert js["closed"] is True and len(js["warnings"]) == 1 and "closing gap" in js["warnings"][0]
    assert "--open" in res.err
    res = cli("track", "import", "--tum", part, "-o", tmp_path / "b.yaml", "--open", "--json")
    js = res.json()
    assert js["closed"] is False and js["warnings"] == [] and js["length_m"] == pytest.approx(244.9, abs=0.1)
    # track show and optimize-raceline on the CSV say so too
    assert "closing gap" in cli("track", "show", part, "--json").json()["warnings"][0]
    # a whole lap gives no warning
    res = cli("track", "import", "--tum", shared_data / "tum-racetrack-database/tracks/Monza.csv",
              "-o", tmp_path / "c.yaml", "--json")
    assert res.json()["warnings"] == []


def test_max_speed_above_the_vehicle_cap_is_reported(cli):
    res = cli("optimize-raceline", "purdue-gp", "--max-speed", "100", "--step", "3", "--json")
    assert res.code == ExitStatus.OK, res.err
    js = res.json()
    assert js["max_speed_mps"] == 5.0 and js["max_speed_asked_mps"] == 100.0
    assert "above av4ev-gokart's max_speed_mps" in res.err and "5 m/s" in js["warnings"][0]
    js = cli("optimize-raceline", "purdue-gp", "--max-speed", "4", "--step", "3", "--json").json()
    assert js["max_speed_mps"] == 4.0 and js["warnings"] == []


def _track(tmp_path, xy, name="t.yaml", w=3.0):
    f = tmp_path / name
    f.write_text("name: t\nclosed: true\ncenterline:\n" + "".join(
        f"  - {{x: {x:.4f}, y: {y:.4f}, w_right: {w}, w_left: {w}}}\n" for x, y in xy))
    return f


def test_track_check(cli, tmp_path):
    ok = cli("track", "check", "purdue-gp", "--json")
    assert ok.code == ExitStatus.OK and ok.json()["ok"] is True and ok.json()["track"] == "purdue-gp"
    assert cli("track", "check", "purdue-gp").err.endswith("ok (432 points, 431.7 m, room for av4ev-gokart "
                                                           "with 0.3 m margin)\n")
    # three collinear points: track show accepts it, track check does not
    line = _track(tmp_path, [(0, 0), (1, 0), (2, 0)], "line.yaml")
    assert cli("track", "show", line).code == ExitStatus.OK
    res = cli("track", "check", line)
    assert res.code == ExitStatus.FAILED and "too sparse" in res.err and len(res.err.strip().splitlines()) == 1
    # a curl that crosses itself
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    circle = np.column_stack([60 * np.cos(th), 60 * np.sin(th)])
    small = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    curl_xy = np.vstack([circle[:100], circle[100] + np.column_stack([4 * np.sin(small), 4 - 4 * np.cos(small)]),
                         circle[101:]])
    curl = _track(tmp_path, curl_xy, "curl.yaml")
    assert cli("track", "show", curl).code == ExitStatus.OK
    res = cli("track", "check", curl, "--json")
    assert res.code == ExitStatus.FAILED and res.json()["ok"] is False
    assert "crosses itself" in res.json()["reason"] or "turns" in res.json()["reason"]
    assert cli("optimize-raceline", curl).code == ExitStatus.USAGE  # the same check there
    # sector lines: far enough apart, or the reason
    ring = _track(tmp_path, circle, "ring.yaml")
    ring.write_text(ring.read_text() + "sectors: [100, 250]\n")
    res = cli("track", "check", ring)
    assert res.code == ExitStatus.OK and res.err.endswith("with 0.3 m margin, 3 sectors from the file)\n")
    assert cli("track", "check", ring, "--json").json()["sectors_m"] == [100.0, 250.0]
    ring.write_text(ring.read_text().replace("sectors: [100, 250]", "sectors: [100, 106]"))
    res = cli("track", "check", ring, "--json")
    assert res.code == ExitStatus.FAILED and res.json()["reason"].startswith(
        "sector 2 is 6.0 m long (from 100.0 to 106.0 m along the centre line): sectors must be at least 10 m apart")
    # too narrow for the vehicle
    narrow = _track(tmp_path, circle, "n.yaml", w=0.5)
    res = cli("track", "check", narrow)
    assert res.code == ExitStatus.FAILED and "too narrow" in res.err


def test_json_names_the_track_the_same_way(cli):
    show = cli("track", "show", "purdue-gp", "--json").json()
    opt = cli("optimize-raceline", "purdue-gp", "--step", "3", "--json").json()
    assert show["track"] == opt["track"] == "purdue-gp" and "name" not in show


def test_one_measured_boundary_is_reported(cli, tmp_path):
    f = tmp_path / "l.yaml"
    f.write_text(GOOD + "left:\n" + "".join(f"  - [{33 * np.cos(t):.4f}, {33 * np.sin(t):.4f}]\n"
                                             for t in np.linspace(0, 2 * np.pi, 60, endpoint=False)))
    js = cli("track", "show", f, "--json").json()
    assert js["has_boundaries"] is True and js["measured_boundaries"] == ["left"]
    assert "measured left, the other from widths" in cli("track", "show", f).err


def test_track_show_length_matches_the_docs(cli):
    js = cli("track", "show", "purdue-gp", "--json").json()
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "track.md").read_text()
    assert f"{js['length_m']:.1f} m" in doc and "431.67" not in doc


def test_choices_are_enums_listed_in_help(cli, capsys, monkeypatch):
    from av4ev_cli.cli.options import Projection
    from av4ev_cli.cli.raceline_cmd import Format, Method
    from av4ev_cli.geo import PROJECTIONS
    from av4ev_cli.raceline import METHODS
    from av4ev_cli.raceline.export import FORMATS

    assert tuple(m.value for m in Method) == tuple(METHODS)
    assert tuple(f.value for f in Format) == tuple(FORMATS)
    assert tuple(p.value for p in Projection) == PROJECTIONS
    monkeypatch.setenv("COLUMNS", "200")  # wide enough that rich does not wrap a choice list
    assert cli("optimize-raceline", "--help").code == ExitStatus.OK
    assert cli("track", "import", "--help").code == ExitStatus.OK
    shown = capsys.readouterr().out
    assert "fastest|mincurv|mincurv-iter|shortest" in shown and "tum|av4ev" in shown and "enu|equirectangular" in shown
    res = cli("optimize-raceline", "purdue-gp", "--format", "xml")
    assert res.code == ExitStatus.USAGE and "--format" in res.err and "tum" in res.err


def test_defaults_match_the_core():
    import inspect

    from av4ev_cli import raceline
    from av4ev_cli.cli.raceline_cmd import optimize_raceline

    params = inspect.signature(optimize_raceline).parameters
    assert params["margin"].default.default == raceline.DEFAULT_MARGIN_M
    assert params["method"].default.default.value == raceline.DEFAULT_METHOD


def test_raceline_options_checked_once_by_the_core_and_named_as_flags(cli, monkeypatch):
    """raceline_cmd has no copies of the core's checks; the core's parameter names become the flags."""
    import inspect

    from av4ev_cli.cli import raceline_cmd, track_cmd

    src = inspect.getsource(raceline_cmd)
    assert "positive(" not in src and "must be a finite number" not in src
    assert "positive(" not in inspect.getsource(track_cmd)  # --half-width, --spacing: the importers check them
    import av4ev_cli.raceline as rl
    from av4ev_cli.errors import InputError

    def named(*a, **k):
        raise InputError("must be a finite number > 0, got 0.0", "step_m")

    monkeypatch.setattr(rl, "optimize", named)
    res = cli("optimize-raceline", "purdue-gp", "--step", "0")
    assert res.code == ExitStatus.USAGE and res.err.strip() == "error: --step: must be a finite number > 0, got 0.0"


def test_crs_reads_projected_surveys(cli, tmp_path, shared_data):
    from pyproj import Transformer

    d = shared_data / "purdue"
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32616", always_xy=True)
    for side in ("left", "right"):
        rows = np.genfromtxt(d / f"boundary_{side}_rtk.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
        e, n = to_utm.transform(rows["Longitude"], rows["Latitude"])
        body = "".join(f"{x:.4f},{y:.4f},{z},{s}\n" for x, y, z, s in
                       zip(e, n, rows["Ellipsoidal_height"], rows["Solution_status"], strict=True))
        (tmp_path / f"{side}.csv").write_text("Easting,Northing,Elevation,Solution status\n" + body)
    origin = "40.437687525,-86.944410401,172.91"
    a = cli("track", "import", "--left", tmp_path / "left.csv", "--right", tmp_path / "right.csv", "--crs",
            "EPSG:32616", "--origin", origin, "-o", tmp_path / "utm.yaml")
    assert a.code == ExitStatus.OK, a.err
    b = cli("track", "import", "--left", d / "boundary_left_rtk.csv", "--right", d / "boundary_right_rtk.csv",
            "--origin", origin, "-o", tmp_path / "ll.yaml")
    assert b.code == ExitStatus.OK, b.err
    ta, tb = load_track(tmp_path / "utm.yaml"), load_track(tmp_path / "ll.yaml")
    assert ta.n_points == tb.n_points and np.abs(ta.xy_m - tb.xy_m).max() < 0.01
    res = cli("track", "import", "--left", tmp_path / "left.csv", "--right", tmp_path / "right.csv", "--crs",
              "EPSG:999999", "-o", tmp_path / "x.yaml")
    assert res.code == ExitStatus.USAGE and res.err.startswith("error: --crs: unknown coordinate reference system")
    res = cli("track", "import", "--left", tmp_path / "left.csv", "--right", tmp_path / "right.csv", "--crs",
              "EPSG:4326", "-o", tmp_path / "x.yaml")
    assert res.code == ExitStatus.USAGE and "geographic" in res.err


def test_no_dead_options():
    from av4ev_cli.cli import options

    assert not hasattr(options, "OUTPUT") and not hasattr(options, "origin_option")


def test_survey_import_reports_its_stages(tmp_path, shared_data):
    """The boundary import calls its progress hook once per stage; a terminal shows the bar."""
    import io

    from av4ev_cli.cli.app import main
    from av4ev_cli.cli.env import Environment, use_env
    from av4ev_cli.track_import import IMPORT_STAGES, import_boundaries

    d = shared_data / "purdue"
    calls = []
    import_boundaries(d / "boundary_left_rtk.csv", d / "boundary_right_rtk.csv", on_stage=lambda: calls.append(1))
    assert len(calls) == IMPORT_STAGES
    err = io.StringIO()
    with use_env(Environment(stdout=io.StringIO(), stderr=err, cwd=tmp_path, stderr_isatty=True)):
        code = main(["track", "import", "--left", str(d / "boundary_left_rtk.csv"), "--right",
                     str(d / "boundary_right_rtk.csv"), "-o", str(tmp_path / "p.yaml")])
    assert code == ExitStatus.OK and "finding the centre line" in err.getvalue()
