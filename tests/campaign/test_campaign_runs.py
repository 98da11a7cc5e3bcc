"""av4ev campaign end to end on short simulated runs: the table, the summary, the worst runs' commands (which
rerun them exactly), --fail-on, failed runs, Ctrl-C, the outputs' rules."""

from __future__ import annotations

import csv
import shlex
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus

SPEC = """\
mode: pursuit
tracks: [purdue-gp]
seeds: 0..1
faults: [none, gnss-dropout@1.5:1]
laps: 1
duration_s: 3
vary: {pursuit.kp: [1.5, 2.5]}
"""


@pytest.fixture
def spec(tmp_path: Path) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, Path]:
    """One small campaign on two workers: (report, csv, parquet)."""
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("campaign")
    (folder / "spec.yaml").write_text(SPEC)
    out_csv, out_parquet = folder / "runs.csv", folder / "runs.parquet"
    result = run_cli(["campaign", folder / "spec.yaml", "--csv", out_csv, "--parquet", out_parquet, "--jobs", "2",
                      "--worst", "8", "--json"], cwd=folder)
    assert result.code == ExitStatus.OK, result.err
    return result.json(), out_csv, out_parquet


def test_one_row_per_run_in_both_tables(campaign: tuple[dict, Path, Path]) -> None:
    import pyarrow.parquet as pq

    report, out_csv, out_parquet = campaign
    rows = list(csv.DictReader(out_csv.open()))
    assert report["runs"] == report["done"] == len(rows) == 8 and report["failed"] == 0
    assert [int(r["run"]) for r in rows] == list(range(8))
    assert {(r["seed"], r["scenario"], r["pursuit.kp"]) for r in rows} == {
        (s, f, k) for s in ("0", "1") for f in ("none", "gnss-dropout@1.5:1") for k in ("1.5", "2.5")}
    table = pq.read_table(out_parquet).to_pylist()
    assert [r["run"] for r in table] == list(range(8))
    for r in table:
        assert r["sim_time_s"] == pytest.approx(3.0, abs=0.05) and r["ended"] == "duration"
        assert 0 < r["rms_cross_track_error_m"] <= r["max_cross_track_error_m"]
        assert r["least_margin_m"] is not None and r["wall_time_s"] > 0
        assert (r["stops"] > 0) == (r["scenario"] != "none")  # a GNSS dropout stops the kart; nothing else does


def test_summary_per_scenario_and_per_value(campaign: tuple[dict, Path, Path]) -> None:
    summary = campaign[0]["summary"]
    assert summary["all"]["runs"] == 8
    assert set(summary["by_scenario"]) == {"none", "gnss-dropout@1.5:1"}
    assert summary["by_scenario"]["none"]["stop_reasons"] == {}
    assert summary["by_scenario"]["gnss-dropout@1.5:1"]["stop_reasons"] == {"gnss-stale": 4}
    assert set(summary["by_value"]["pursuit.kp"]) == {"1.5", "2.5"}
    assert all(g["runs"] == 4 and g["off_track_rate"] == 0.0 for g in summary["by_value"]["pursuit.kp"].values())


def test_the_worst_runs_come_first_and_their_commands_rerun_them(cli, campaign: tuple[dict, Path, Path]) -> None:
    worst = campaign[0]["worst"]
    assert len(worst) == 8 and all(w["stops"] for w in worst[:4]) and not any(w["stops"] for w in worst[4:])
    for row in (worst[0], worst[-1]):  # a faulted run and a clean one, each with its varied config
        words = shlex.split(row["command"])
        assert words[:2] == ["av4ev", "drive"] and "--config" in words
        again = cli(*words[1:], "--log", Path(campaign[1]).parent / f"again-{row['run']}.mcap", "--json", "--force")
        assert again.code == ExitStatus.OK, again.err
        summary = again.json()
        for key in ("rms_cross_track_error_m", "max_cross_track_error_m", "off_track_events", "lap_times_s",
                    "sim_time_s"):
            assert summary[key] == row[key], key
        assert len(summary["stops"]) == row["stops"]


def test_fail_on_stop_exits_1_and_names_the_runs(cli, spec: Path) -> None:
    result = cli("campaign", spec, "--jobs", "1", "--fail-on", "stop", "--fail-on", "off-track", "--json")
    assert result.code == ExitStatus.FAILED
    assert result.json()["fail_on"] == {"stop": [4, 5, 6, 7], "off-track": []}  # the runs of the GNSS dropout
    assert cli("campaign", spec, "--fail-on", "sometimes").code == ExitStatus.USAGE


def test_a_run_that_raises_is_a_failed_row_and_the_campaign_goes_on(cli, spec: Path, tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from av4ev_cli.campaign import runs

    real = runs._drive

    def flaky(plan, run, started):
        if run.index == 1:
            raise RuntimeError("the simulator fell over")
        return real(plan, run, started)

    monkeypatch.setattr(runs, "_drive", flaky)
    spec.write_text(SPEC.replace("faults: [none, gnss-dropout@1.5:1]", "faults: [none]"))
    result = cli("campaign", spec, "--jobs", "1", "--csv", tmp_path / "t.csv", "--json", "--fail-on", "off-track")
    report = result.json()
    assert result.code == ExitStatus.FAILED and report["done"] == 4 and report["failed"] == 1
    assert report["worst"][0]["run"] == 1 and report["worst"][0]["error"] == "RuntimeError: the simulator fell over"
    rows = list(csv.DictReader((tmp_path / "t.csv").open()))
    assert [r["failed"] for r in rows] == ["False", "True", "False", "False"]


def test_a_run_past_its_timeout_is_a_failed_row(cli, spec: Path) -> None:
    spec.write_text(SPEC.replace("seeds: 0..1", "seeds: [0]").replace("vary: {pursuit.kp: [1.5, 2.5]}",
                                                                     "timeout_s: 0.001"))
    result = cli("campaign", spec, "--jobs", "1")
    assert result.code == ExitStatus.OK  # no --fail-on: the failures are said, not gated
    assert "2 of 2 runs, 2 failed" in result.err and result.err.count("timed out after 0.001 s") == 2


def test_ctrl_c_keeps_the_finished_rows(cli, spec: Path, tmp_path: Path, ctrl_c_on_the_third_run) -> None:
    seen, _ = ctrl_c_on_the_third_run
    result = cli("campaign", spec, "--jobs", "1", "--csv", tmp_path / "part.csv")
    assert result.code == ExitStatus.SIGINT and "2 of 8 runs finished" in result.err
    assert [int(r["run"]) for r in csv.DictReader((tmp_path / "part.csv").open())] == seen


def test_outputs_are_never_an_input_nor_replaced_without_force(cli, spec: Path, tmp_path: Path) -> None:
    assert cli("campaign", spec, "--csv", spec).code == ExitStatus.USAGE
    (tmp_path / "old.csv").write_text("keep\n")
    refused = cli("campaign", spec, "--csv", tmp_path / "old.csv")
    assert refused.code == ExitStatus.USAGE and (tmp_path / "old.csv").read_text() == "keep\n"
    assert cli("campaign", spec, "--dask", "tcp://x:1", "--jobs", "2").code == ExitStatus.USAGE


def test_without_the_extra_parquet_says_how_to_install_it(cli, spec: Path, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    result = cli("campaign", spec, "--parquet", tmp_path / "t.parquet")
    assert result.code == ExitStatus.USAGE and "[campaign]" in result.err
    assert len(result.err.strip().splitlines()) == 1


def test_a_real_ctrl_c_on_two_workers_writes_the_rows_and_exits_130_soon(tmp_path: Path) -> None:
    """SIGINT to the campaign: the runs not started are cancelled (it does not wait for the whole matrix)."""
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import sigint_default

    spec = tmp_path / "long.yaml"
    spec.write_text("mode: pursuit\ntracks: [purdue-gp]\nseeds: 0..199\nlaps: 1\nduration_s: 30\n")
    proc = subprocess.Popen([sys.executable, "-m", "av4ev_cli", "campaign", str(spec), "--jobs", "2", "--csv",
                             str(tmp_path / "part.csv")], stderr=subprocess.PIPE, text=True, preexec_fn=sigint_default)
    time.sleep(5)  # a few seconds in: some runs done, most not started (200 runs of 30 s take a minute on two cores)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == ExitStatus.SIGINT, err
    assert time.monotonic() - t0 < 15  # at most the runs in progress, not the 200
    rows = list(csv.DictReader((tmp_path / "part.csv").open()))
    assert 0 <= len(rows) < 200 and f"{len(rows)} of 200 runs finished" in err
