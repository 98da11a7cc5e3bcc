"""``av4ev raceline compare``: line files of three formats, figures against the optimiser's, sectors, exit 1 off track."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _helpers import circle_track, vehicle

from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.raceline import optimize
from av4ev_cli.raceline.compare import compare_lines, read_line
from av4ev_cli.raceline.export import tum_table, write_av4ev_csv, write_tum_csv
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

KART = load_vehicle(shipped_dir("calibrations") / "av4ev-gokart.yaml")


@pytest.fixture(scope="module")
def purdue_lines(tmp_path_factory):
    """The optimiser's mincurv line of purdue-gp in both export formats, and the result itself."""
    folder = tmp_path_factory.mktemp("lines")
    tr = load_track(shipped_dir("tracks") / "purdue-gp.yaml")
    res = optimize(tr, KART, None, "mincurv", 0.3)
    ln = res.line
    tum, xyv = folder / "mincurv.csv", folder / "mincurv_xyv.csv"
    write_tum_csv(tum, tum_table(ln.s_m, ln.xy_m, ln.yaw_rad, ln.kappa_radpm, ln.v_mps, ln.ax_mps2, ln.length_m,
                                 True))
    write_av4ev_csv(xyv, ln.xy_m, ln.v_mps, True)
    return tr, res, tum, xyv


def test_reads_the_three_formats(purdue_lines, tmp_path):
    tr, res, tum, xyv = purdue_lines
    a, b = read_line(tum), read_line(xyv)
    assert a.shape == b.shape == (len(res.line.xy_m) + 1, 2)  # the closing point repeated
    assert np.abs(a - b).max() < 1e-3
    tumdb = tmp_path / "line.csv"
    tumdb.write_text("# x_m,y_m\n" + "\n".join(f"{x:.6f},{y:.6f}" for x, y in res.line.xy_m) + "\n")
    assert np.abs(read_line(tumdb) - res.line.xy_m).max() < 1e-5


@pytest.mark.parametrize("text, where", [("1,2\n3,x\n", ":2"), ("# x_m,y_m\n1,2,3\n", ":2"), ("", "no points"),
                                         ("1,2\n3,4,5\n", "different numbers")])
def test_bad_line_files_name_the_place(tmp_path, text, where):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=where):
        read_line(f)


def test_figures_agree_with_the_optimiser(purdue_lines):
    tr, res, tum, xyv = purdue_lines
    cmp = compare_lines(tr, [("tum", read_line(tum)), ("xyv", read_line(xyv))], KART)
    for rep in cmp.lines:
        m = rep.metrics
        assert m.lap_time_s == pytest.approx(res.line.lap_time_s, rel=2e-3)
        assert m.length_m == pytest.approx(res.line.length_m, rel=1e-3)
        assert m.kappa_sq_integral == pytest.approx(res.line.kappa_sq_integral, rel=0.03)
        assert sum(rep.sector_times_s) == pytest.approx(m.lap_time_s, rel=1e-9)
        assert all(t > 0.2 * m.lap_time_s for t in rep.sector_times_s)
        for margin in (rep.margin_left_m, rep.margin_right_m):
            assert 0.28 < margin < 0.4  # 0.3 m asked of the optimiser, on resampled points
        assert rep.outside_at is None
    assert cmp.centerline.metrics.lap_time_s == pytest.approx(res.centerline.lap_time_s, rel=1e-3)


def test_circle_sectors_are_thirds_and_margins_exact():
    tr = circle_track(50.0, 5.0)
    veh = vehicle(width_m=1.0, a_mps2=5.0, v_max_mps=20.0)
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False) + 0.3  # starts away from the start line
    inner = np.column_stack([46.0 * np.cos(th), 46.0 * np.sin(th)])
    cmp = compare_lines(tr, [("inner", inner)], veh)
    rep = cmp.lines[0]
    lap = rep.metrics.lap_time_s
    assert lap == pytest.approx(2 * np.pi * np.sqrt(46.0 / 5.0), rel=5e-3)
    assert rep.sector_times_s == pytest.approx([lap / 3] * 3, rel=2e-3)
    assert rep.margin_left_m == pytest.approx(1.0 - 0.5, abs=0.01)  # the inner edge is left (counter-clockwise)
    assert rep.margin_right_m == pytest.approx(9.0 - 0.5, abs=0.01)


def test_command_json_plot_and_off_track_exit_1(cli, purdue_lines, tmp_path):
    tr, res, tum, xyv = purdue_lines
    png = tmp_path / "cmp.png"
    out = cli("raceline", "compare", "purdue-gp", tum, xyv, "--plot", png, "--json")
    assert out.code == ExitStatus.OK, out.err
    js = out.json()
    assert [ln["name"] for ln in js["lines"]] == [str(tum), str(xyv)]
    assert js["leaves_track"] == [] and js["plot"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = cli("raceline", "compare", "purdue-gp", tum, "--plot", png)
    assert again.code == ExitStatus.USAGE and "--force" in again.err  # an existing plot is not replaced unasked
    shifted = tmp_path / "shifted.csv"
    write_av4ev_csv(shifted, res.line.xy_m + np.array([3.0, 0.0]), res.line.v_mps, True)
    off = cli("raceline", "compare", "purdue-gp", tum, shifted, "--json")
    assert off.code == ExitStatus.FAILED
    js = off.json()
    assert js["leaves_track"] == [str(shifted)]
    bad = next(ln for ln in js["lines"] if ln["name"] == str(shifted))
    assert bad["leaves_track"] and bad["n_points_outside"] > 0 and bad["min_margin_left_m"] < 0
    assert "leaves the track at s = " in off.err and "shifted.csv" in off.err
    missing = cli("raceline", "compare", "purdue-gp", Path(tmp_path / "none.csv"))
    assert missing.code == ExitStatus.USAGE and "none.csv" in missing.err and "Traceback" not in missing.err


def test_open_track_fastest_line_and_its_sectors():
    from _helpers import stadium_xy

    from av4ev_cli.track import Track

    xy = stadium_xy(np.arange(0.0, 300.0, 1.0))
    tr = Track("open", xy, np.full(len(xy), 5.0), np.full(len(xy), 5.0), False)
    veh = vehicle()
    res = optimize(tr, veh, 1.0, "fastest", 0.3)
    assert res.line.lap_time_s <= min(c.lap_time_s for c in res.search.candidates)
    rep = compare_lines(tr, [("fastest", res.line.xy_m)], veh).lines[0]
    assert sum(rep.sector_times_s) == pytest.approx(rep.metrics.lap_time_s, rel=1e-9)
    assert rep.metrics.lap_time_s == pytest.approx(res.line.lap_time_s, rel=5e-3)
    assert rep.outside_at is None and min(rep.margin_left_m, rep.margin_right_m) > 0.29


def test_tum_database_race_line_on_its_track(cli, shared_data):
    db = shared_data / "tum-racetrack-database"
    out = cli("raceline", "compare", db / "tracks" / "Monza.csv", db / "racelines" / "Monza.csv",
              "--vehicle", "race-car", "--json")
    assert out.code == ExitStatus.OK, out.err
    js = out.json()
    line, centre = js["lines"][0], js["centerline"]
    assert not line["leaves_track"] and js["leaves_track"] == []
    assert line["lap_time_s"] < centre["lap_time_s"]
    assert sum(line["sector_times_s"]) == pytest.approx(line["lap_time_s"], abs=1e-3)
    assert line["kappa_sq_integral"] < centre["kappa_sq_integral"]


@pytest.mark.parametrize("name, content, said", [
    ("none.csv", None, "file not found"),
    ("nul.csv", b"1,2\n3,\x004\n", "binary data (NUL byte), expected a race line CSV"),
    ("latin1.csv", "# x_m,y_m\n1,2\n3,4 # \xe9t\xe9\n".encode("latin-1"), "not UTF-8 text"),
    ("huge.csv", b"1.0,2.0\n" * 2000, "larger than the 4096 bytes allowed for a race line CSV"),
    ("folder", "dir", "is a directory"),
])
def test_unreadable_line_files_are_one_line_exit_2(cli, tmp_path, monkeypatch, name, content, said):
    """Read through files.read_input_text: missing, binary, not UTF-8, too large: one line naming the file."""
    from av4ev_cli.raceline import line_csv

    monkeypatch.setattr(line_csv, "MAX_LINE_BYTES", 4096)
    path = tmp_path / name
    if content == "dir":
        path.mkdir()
    elif content is not None:
        path.write_bytes(content)
    r = cli("raceline", "compare", "purdue-gp", path)
    lines = [ln for ln in r.err.splitlines() if ln.strip()]
    assert r.code == ExitStatus.USAGE and len(lines) == 1 and "Traceback" not in r.err, r.err
    assert said in lines[0] and name in lines[0]
    if content not in (None, "dir"):
        with pytest.raises(InputError) as e:
            read_line(path)
        assert e.value.where == str(path)


def test_a_line_file_at_the_limit_is_read(tmp_path, monkeypatch):
    from av4ev_cli.raceline import line_csv

    path = tmp_path / "ok.csv"
    path.write_bytes(b"\xef\xbb\xbf# x_m,y_m\n" + b"".join(f"{i}.0,{i % 7}.0\n".encode() for i in range(300)))
    monkeypatch.setattr(line_csv, "MAX_LINE_BYTES", path.stat().st_size)
    assert read_line(path).shape == (300, 2)  # a BOM is dropped, as for every text input


def test_one_reader_for_every_line_form(tmp_path):
    """The drive and raceline compare read race lines alike (raceline/line_csv.py): a TUM trajectory
    with or without its header, a TUM database line by its header names, x,y,v and x,y rows."""
    from av4ev_cli.drive.race_line import read_raceline_csv
    from av4ev_cli.raceline.line_csv import read_line_csv

    rows = [(0, 0.0, 0.0, 0, 0, 3.0, 0), (1, 1.0, 0.0, 0, 0, 3.5, 0), (2, 1.0, 1.0, 0, 0, 4.0, 0)]
    body = "".join("; ".join(str(v) for v in r) + "\n" for r in rows)
    forms = {"tum.csv": "# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2\n" + body,
             "bare-tum.csv": body,  # no header: seven ;-columns are a TUM trajectory (not s, x)
             "db.csv": "# w_tr_right_m,x_m,w_tr_left_m,y_m\n" + "".join(f"2,{r[1]},2,{r[2]}\n" for r in rows),
             "xyv.csv": "".join(f"{r[1]},{r[2]},{r[5]}\n" for r in rows)}
    want = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    for name, text in forms.items():
        (tmp_path / name).write_text(text)
        got = read_line_csv(tmp_path / name)
        assert np.array_equal(got.xy_m, want), name
        assert np.array_equal(read_line(tmp_path / name), want), name
        if name == "db.csv":
            assert got.v_mps is None
            with pytest.raises(InputError, match="no speeds"):
                read_raceline_csv(tmp_path / name)
        else:
            assert got.v_mps.tolist() == [3.0, 3.5, 4.0], name
            assert read_raceline_csv(tmp_path / name, closed=False).v_mps.tolist() == [3.0, 3.5, 4.0]
    (tmp_path / "nan.csv").write_text("0,0,1\n1,nan,2\n")
    with pytest.raises(InputError, match="finite numbers") as e:
        read_raceline_csv(tmp_path / "nan.csv")
    assert e.value.where.endswith("nan.csv:2")
    (tmp_path / "bin.csv").write_bytes(b"\x00\xff" * 100)
    with pytest.raises(InputError):
        read_raceline_csv(tmp_path / "bin.csv")


def test_a_spreadsheet_header_without_hash_is_read(tmp_path):
    from av4ev_cli.raceline.line_csv import read_line_csv

    path = tmp_path / "sheet.csv"
    path.write_text("x,y,v\n0,0,1\n1,0,2\n1,1,3\n")
    got = read_line_csv(path)
    assert got.xy_m.tolist() == [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]] and got.v_mps.tolist() == [1.0, 2.0, 3.0]
    (tmp_path / "words.csv").write_text("hello,world\n0,0\n")  # names that are no columns of a line
    with pytest.raises(InputError, match="not a row of numbers"):
        read_line_csv(tmp_path / "words.csv")
