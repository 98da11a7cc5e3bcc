"""``av4ev laps`` on a log written by ``drive --backend kart`` against the software kart (``av4ev emulate``): the
laps are the summary's, as on a sim log. The kart runs in real time: a lap takes about 90 s (slow)."""

from __future__ import annotations

import pytest
from conftest import kart_config

from av4ev_cli.errors import ExitStatus

PREFLIGHT_OK = ("--kill-switch-tested", "--preflight-duration", "1")


@pytest.mark.slow
def test_laps_of_a_kart_log_are_the_drive_summarys(cli, tmp_path, kart):
    emu = kart(**kart_config(pose=True, imu_heading_offset_deg=222.0, slcan_pty=False, seed=3))
    log = tmp_path / "kart.mcap"
    r = cli("drive", "--mode", "pursuit", "--backend", "kart", "--mcs-port", emu.mcs_port, "--gnss-port",
            emu.gnss_port, "--imu-port", emu.imu_port, "--arm", "--laps", "1", "--duration", "150",
            "--log", log, "--json", *PREFLIGHT_OK)
    assert r.code == ExitStatus.OK, r.err
    summary = r.json()
    assert summary["backend"] == "kart" and summary["laps_completed"] == 1, summary
    res = cli("laps", log, "--json")
    assert res.code == ExitStatus.OK, res.err
    run = res.json()["runs"][0]
    assert [lap["lap_time_s"] for lap in run["laps"]] == summary["lap_times_s"]
    assert [lap["sector_times_s"] for lap in run["laps"]] == summary["sector_times_s"]
