"""optimize-raceline's files (raceline/line_outputs.py): the CSV in both formats, the track YAML, the plot."""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import circle_track, vehicle

from av4ev_cli.files import WriteFailed
from av4ev_cli.raceline import optimize
from av4ev_cli.raceline.line_csv import read_line_csv
from av4ev_cli.raceline.line_outputs import line_csv_text, write_line_outputs
from av4ev_cli.track import load_track
from av4ev_cli.track_io import save_track


@pytest.fixture(scope="module")
def result():
    return optimize(circle_track(20.0, 3.0, 120), vehicle(v_max_mps=8.0), step_m=2.0, method="shortest")


def test_both_csv_formats_hold_the_line(result):
    tum = line_csv_text(result, "tum")
    assert tum.startswith("# s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2")
    rows = np.loadtxt(tum.splitlines()[1:], delimiter=";")
    assert len(rows) == len(result.line.xy_m) + 1 and rows[-1, 0] == pytest.approx(result.line.length_m)  # closed
    av4ev = line_csv_text(result, "av4ev")
    xyv = np.loadtxt(av4ev.splitlines(), delimiter=",")
    assert np.allclose(xyv[:-1, :2], result.line.xy_m, atol=1e-3) and np.allclose(xyv[-1], xyv[0])


def test_the_files_are_written_together_and_named_in_order(result, tmp_path):
    track_yaml = tmp_path / "circle.yaml"
    save_track(circle_track(20.0, 3.0, 120), track_yaml)
    out, plot = tmp_path / "line.csv", tmp_path / "line.png"
    written = write_line_outputs(result, out, "av4ev", track_yaml, track_yaml, plot)
    assert list(written) == ["output", "track_file", "plot"]
    assert written == {"output": str(out), "track_file": str(track_yaml), "plot": str(plot)}
    assert plot.read_bytes().startswith(b"\x89PNG")
    line = read_line_csv(out)
    assert len(line.xy_m) == len(result.line.xy_m) + 1 and line.v_mps is not None
    stored = load_track(track_yaml).raceline
    assert stored is not None and np.allclose(stored, result.xyv(), atol=1e-3)
    assert write_line_outputs(result, None, "tum", None, None, None) == {}


def test_nothing_is_written_when_one_file_fails(result, tmp_path):
    out, plot = tmp_path / "line.csv", tmp_path / "sub" / "line.png"  # no such folder: the plot fails
    with pytest.raises(WriteFailed):
        write_line_outputs(result, out, "tum", None, None, plot)
    assert not out.exists() and list(tmp_path.iterdir()) == []
