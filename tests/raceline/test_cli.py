"""``av4ev optimize-raceline`` end to end: options, files, JSON, and bad input (one line, exit 2/1)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from _helpers import stadium_xy

from av4ev_cli.errors import ExitStatus, WorkFailed
from av4ev_cli.geo import tum_psi_to_yaw
from av4ev_cli.raceline.export import TUM_HEADER, read_tum_csv
from av4ev_cli.resources import shipped_dir
from av4ev_cli.track import load_track

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "calibrations" / "race-car.yaml"
KEYS = {"length_m", "lap_time_s", "max_abs_kappa", "kappa_sq_integral", "min_margin_m", "solve_time_s", "n_points",
        "method", "iterations"}


def _one_line_error(res, code: int) -> None:
    assert res.code == code, res.err
    assert res.out == ""
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.err
    assert "Traceback" not in res.err


def test_json_summary_on_shipped_track(cli):
    res = cli("optimize-raceline", "purdue-gp", "--json")
    assert res.code == ExitStatus.OK, res.err
    js = res.json()
    assert set(js) >= KEYS
    assert js["method"] == "fastest" and js["iterations"] >= 2
    assert 400 < js["length_m"] < 470
    assert js["min_margin_m"] > 0.29
    assert js["lap_time_s"] < js["centerline_lap_time_s"]
    assert js["kappa_sq_integral"] < js["centerline_kappa_sq_integral"]


def test_tum_output_file_and_plot(cli, tmp_path):
    out, png = tmp_path / "rl.csv", tmp_path / "rl.png"
    res = cli("optimize-raceline", "purdue-gp", "--method", "mincurv", "--step", "2", "--max-speed", "4",
              "--margin", "0.5", "-o", out, "--plot", png, "--json")
    assert res.code == ExitStatus.OK, res.err
    js = res.json()
    assert js["method"] == "mincurv" and js["iterations"] == 1 and js["max_speed_mps"] == 4
    assert out.read_text().splitlines()[0] == TUM_HEADER
    tab = read_tum_csv(out)
    assert tab.shape == (js["n_points"] + 1, 7)  # closed: first point repeated at the end
    assert np.allclose(tab[0, 1:3], tab[-1, 1:3]) and tab[-1, 0] == pytest.approx(js["length_m"], abs=1e-3)
    assert np.all(np.diff(tab[:, 0]) > 0)
    assert tab[:, 5].max() <= 4.0 + 1e-4
    # psi is TUM's (from north): converting back gives the direction of travel
    yaw = tum_psi_to_yaw(tab[:-1, 3])
    step = np.diff(tab[:, 1:3], axis=0)
    cos = (np.cos(yaw) * step[:, 0] + np.sin(yaw) * step[:, 1]) / np.hypot(*step.T)
    assert cos.min() > 0.95
    assert js["min_margin_m"] > 0.49
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_av4ev_format(cli, tmp_path):
    out = tmp_path / "wp.csv"
    res = cli("optimize-raceline", "purdue-gp", "--format", "av4ev", "-o", out, "--step", "3", "--json")
    assert res.code == ExitStatus.OK, res.err
    rows = np.loadtxt(out, delimiter=",")
    assert rows.shape == (res.json()["n_points"] + 1, 3)
    assert np.allclose(rows[0], rows[-1]) and rows[:, 2].max() <= 5.0


def test_write_track_keeps_the_rest(cli, tmp_path):
    src = shipped_dir("tracks") / "purdue-gp.yaml"
    dst = tmp_path / "gp.yaml"
    shutil.copy(src, dst)
    res = cli("optimize-raceline", dst, "--write-track", "--step", "3", "--json")
    assert res.code == ExitStatus.OK, res.err
    before, after = load_track(src), load_track(dst)
    assert after.raceline is not None and len(after.raceline) == res.json()["n_points"]
    assert np.array_equal(before.xy_m, after.xy_m) and after.source == before.source
    assert "# Centre line in driving order" in dst.read_text()


def test_tum_csv_input_with_race_car(cli, shared_data):
    res = cli("optimize-raceline", shared_data / "tum-racetrack-database" / "tracks" / "Spielberg.csv",
              "--vehicle", CAR, "--json")
    assert res.code == ExitStatus.OK, res.err
    js = res.json()
    assert js["step_m"] == pytest.approx(3.0, abs=0.01) and js["min_margin_m"] > 0.29


def test_table_output(cli):
    res = cli("optimize-raceline", "purdue-gp", "--step", "3")
    assert res.code == ExitStatus.OK, res.err
    assert res.out == "" and "lap time" in res.err


def _write_track(path: Path, xy: np.ndarray, w: float, closed: bool = True) -> Path:
    rows = "\n".join(f"  - {{x: {x:.4f}, y: {y:.4f}, w_right: {w}, w_left: {w}}}" for x, y in xy)
    path.write_text(f"name: t\nclosed: {'true' if closed else 'false'}\ncenterline:\n{rows}\n")
    return path


def _circle(n: int, r: float = 30.0) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([r * np.cos(th), r * np.sin(th)])


@pytest.mark.parametrize("args, needle", [
    (["--step", "0"], "--step"),
    (["--step", "nan"], "--step"),
    (["--step", "100"], "too coarse"),
    (["--step", "1e-9"], "too fine"),
    (["--margin", "-1"], "--margin"),
    (["--max-speed", "-3"], "--max-speed"),
    (["--method", "fast"], "--method"),
    (["--format", "xml"], "--format"),
    (["--vehicle", "no-such-kart"], "no-such-kart"),
    (["-o", "/nonexistent-dir/x.csv"], "does not exist"),
])
def test_bad_options(cli, args, needle):
    res = cli("optimize-raceline", "purdue-gp", *args)
    _one_line_error(res, 2)
    assert needle in res.err


def test_narrow_track_names_s(cli, tmp_path):
    xy = _circle(200)
    p = tmp_path / "narrow.yaml"
    rows = []
    for i, (x, y) in enumerate(xy):
        w = 0.8 if 50 <= i < 60 else 3.0  # 1.6 m wide there: kart 1.32 + 2 x 0.3 does not fit
        rows.append(f"  - {{x: {x:.4f}, y: {y:.4f}, w_right: {w}, w_left: {w}}}")
    p.write_text("name: narrow\nclosed: true\ncenterline:\n" + "\n".join(rows) + "\n")
    res = cli("optimize-raceline", p)
    _one_line_error(res, 2)
    assert "too narrow" in res.err and "s = " in res.err and " m" in res.err
    s_named = float(res.err.split("s = ")[1].split()[0])
    assert 2 * np.pi * 30 * 50 / 200 - 2 < s_named < 2 * np.pi * 30 * 60 / 200 + 2


def test_self_intersecting_centre_line(cli, tmp_path):
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    xy = np.column_stack([40 * np.sin(t), 25 * np.sin(2 * t) + 3 * np.cos(t)])  # lemniscate-like
    xy[30:36] = xy[30:36][::-1]  # a glitch: six points reversed make a tiny loop
    res = cli("optimize-raceline", _write_track(tmp_path / "x.yaml", xy, 3.0))
    _one_line_error(res, 2)
    assert "crosses itself" in res.err or "turns" in res.err


def test_self_intersecting_small_loop(cli, tmp_path):
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    xy = np.column_stack([60 * np.cos(th), 60 * np.sin(th)])
    loop = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    xy = np.vstack([xy[:100], xy[100] + np.column_stack([4 * np.sin(loop), 4 - 4 * np.cos(loop)]) * 1.0, xy[101:]])
    res = cli("optimize-raceline", _write_track(tmp_path / "loop.yaml", xy, 3.0))
    _one_line_error(res, 2)
    assert "crosses itself" in res.err or "turns" in res.err


def test_too_sparse_centre_line(cli, tmp_path):
    res = cli("optimize-raceline", _write_track(tmp_path / "few.yaml", _circle(6), 3.0))
    _one_line_error(res, 2)
    assert "too sparse" in res.err
    xy = np.vstack([_circle(200)[:120], _circle(200)[180:]])  # a 60-point hole
    res = cli("optimize-raceline", _write_track(tmp_path / "gap.yaml", xy, 3.0))
    _one_line_error(res, 2)
    assert "too sparse" in res.err and "s = " in res.err


def test_write_track_needs_yaml(cli, shared_data):
    res = cli("optimize-raceline", shared_data / "purdue" / "centerline_2024_with_width.csv", "--write-track")
    _one_line_error(res, 2)


def test_solver_failure_is_exit_1(cli, monkeypatch):
    from av4ev_cli.raceline import mincurv

    def broken(*a, **k):
        raise WorkFailed("race line QP not solved: OSQP status 'primal infeasible'")

    monkeypatch.setattr(mincurv, "_solve_qp", broken)
    res = cli("optimize-raceline", "purdue-gp")
    _one_line_error(res, 1)
    assert "OSQP" in res.err


def test_solver_failure_maps_to_workfailed(monkeypatch):
    """Interior point stopped after one step and OSQP after one iteration: a real failure, WorkFailed."""
    from av4ev_cli.raceline import ipm, mincurv, optimize
    from av4ev_cli.vehicle import load_vehicle

    monkeypatch.setattr(ipm, "MAX_ITER", 1)
    monkeypatch.setitem(mincurv.OSQP_SETTINGS, "max_iter", 1)
    with pytest.raises(WorkFailed, match="interior-point method did not converge and OSQP ended"):
        optimize(load_track(shipped_dir("tracks") / "purdue-gp.yaml"),
                 load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml"), 3.0, "mincurv", 0.3)


def test_stadium_lap_through_the_command(cli, tmp_path):
    """What a team would run: a stadium track file and a 5 m/s^2 vehicle file, JSON out (closed form 26.5926 s)."""

    length = 200 + 2 * math.pi * 30
    xy = stadium_xy(np.arange(388) * (length / 388))
    rows = "\n".join(f"  - {{x: {x:.4f}, y: {y:.4f}, w_right: 5.0, w_left: 5.0}}" for x, y in xy)
    track = tmp_path / "stadium.yaml"
    track.write_text(f"name: stadium\nclosed: true\ncenterline:\n{rows}\n")
    veh = yaml.safe_load(CAR.read_text())
    veh.update(name="slow", width_m=1.0, track_width_m=0.9, max_speed_mps=20.0, max_accel_mps2=5.0, max_decel_mps2=5.0,
               max_lat_accel_mps2=5.0)
    vfile = tmp_path / "slow.yaml"
    vfile.write_text(yaml.safe_dump(veh))
    res = cli("optimize-raceline", track, "--vehicle", vfile, "--json")
    assert res.code == ExitStatus.OK, res.err
    out = json.loads(res.out)
    assert out["step_m"] == pytest.approx(1.0, abs=0.01)
    assert out["centerline_lap_time_s"] == pytest.approx(26.5926, rel=1e-3)
    assert out["lap_time_s"] < out["centerline_lap_time_s"]
    assert out["ipm_failed"] == 0 and out["osqp_checked"] >= 1  # OSQP confirmed 3 of the 4 QPs here (measured)
