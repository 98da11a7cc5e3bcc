"""Cross-track error: the exact distance to the race line (polyline.EdgeDistance), per logged tick and
for the whole trace at the end, the same numbers both ways."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from av4ev_cli.drive.drive_config import DriveConfig
from av4ev_cli.drive.loop import DriveSetup, run
from av4ev_cli.drive.race_line import race_line_for
from av4ev_cli.log.mcap_log import read_mcap
from av4ev_cli.log.run_log import RunLog
from av4ev_cli.polyline import EdgeDistance
from av4ev_cli.sim.faults import Faults
from av4ev_cli.sim.sim_backend import make_sim_backend
from av4ev_cli.track import load_track
from av4ev_cli.vehicle import load_vehicle

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("closed", [True, False])
def test_one_point_is_the_same_distance_as_the_grids(closed):
    rng = np.random.default_rng(1)
    a = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    line = np.column_stack([40 * np.cos(a) + rng.normal(0, 0.2, 500), 20 * np.sin(2 * a)])
    ed = EdgeDistance(line, closed)
    q = np.vstack([line[rng.integers(0, 500, 300)] + rng.normal(0, 1.0, (300, 2)),
                   rng.uniform(-300, 300, (50, 2)), line[:3]])
    one = np.array([ed.one(x, y) for x, y in q])
    assert np.allclose(one, ed(q), rtol=0, atol=1e-9)
    assert np.allclose(one[-3:], 0.0, atol=1e-12)


def test_the_logged_and_the_summary_errors_agree(tmp_path):
    track = load_track(REPO / "tracks" / "purdue-gp.yaml")
    veh = load_vehicle(REPO / "calibrations" / "av4ev-gokart.yaml")
    cfg = DriveConfig()
    line, _ = race_line_for(track, veh, None, 4.0)
    be, _ = make_sim_backend("pursuit", track, line, veh, None, cfg, 0, Faults())
    setup = DriveSetup("pursuit", track, line, veh, cfg, duration_s=20.0, max_speed_mps=4.0)
    rl = RunLog(tmp_path / "x.mcap", {"test": "1"}, t0_ns=0)
    try:
        res = run(setup, be, rl)
    finally:
        rl.close()
    tr = res.trace
    xy = np.column_stack([tr.x_m, tr.y_m])
    want = EdgeDistance(line.xy_m, line.closed)(xy)
    assert np.array_equal(np.asarray(tr.xte_m), want)
    s = res.summary
    assert s["max_cross_track_error_m"] == round(float(want.max()), 4)
    assert s["rms_cross_track_error_m"] == round(float(np.sqrt(np.mean(want**2))), 4)
    assert 0.0 < s["rms_cross_track_error_m"] < 0.3
    logged = {round(m.payload["t_s"], 6): m.payload["xte_m"] for m in read_mcap(tmp_path / "x.mcap", ("/sim/truth",))}
    by_t = {round(t, 6): e for t, e in zip(tr.t_s, tr.xte_m, strict=True)}
    assert len(logged) > 150
    assert all(e == pytest.approx(by_t[t], abs=1e-9) for t, e in logged.items())
