"""The same campaign on a Dask cluster (a LocalCluster of two worker processes) gives the local table, value for
value but wall time."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from av4ev_cli.errors import ExitStatus

SPEC = """\
mode: pursuit
tracks: [purdue-gp]
seeds: [0, 1, 2]
faults: [none, gnss-dropout@1:1]
laps: 1
duration_s: 2
"""


def table(path: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(path.open()))
    for row in rows:
        assert float(row.pop("wall_time_s")) > 0
    return rows


def test_a_dask_cluster_gives_the_local_table(cli, tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    local = cli("campaign", spec, "--jobs", "2", "--csv", tmp_path / "local.csv")
    assert local.code == ExitStatus.OK, local.err
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = cli("campaign", spec, "--dask", cluster.scheduler_address, "--csv", tmp_path / "dask.csv")
    assert on_dask.code == ExitStatus.OK, on_dask.err
    assert table(tmp_path / "dask.csv") == table(tmp_path / "local.csv")
    assert len(table(tmp_path / "local.csv")) == 6


def test_an_unreachable_scheduler_is_one_line(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("dask.distributed")
    from av4ev_cli.campaign import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    result = cli("campaign", spec, "--dask", "tcp://127.0.0.1:9")
    assert result.code == ExitStatus.FAILED and "cannot reach the scheduler" in result.err
    assert len(result.err.strip().splitlines()) == 1
