"""av4ev campaign --plot: the page of a real small campaign, the output's rules, the page's data against the rows,
and the pages nobody plans for (no laps, no finished run, one scenario, many, several tracks, Ctrl-C)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from av4ev_cli.campaign import plot
from av4ev_cli.campaign.runs import FIGURES, Plan
from av4ev_cli.campaign.spec import CampaignSpec
from av4ev_cli.errors import ExitStatus

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SPEC = """\
mode: pursuit
tracks: [purdue-gp]
seeds: 0..1
faults: [none, gnss-dropout@1.5:1]
laps: 1
duration_s: 3
"""


def png_size(path: Path) -> tuple[int, int]:
    """(height, width) in pixels of a PNG file, which must be one."""
    import matplotlib.image

    assert path.read_bytes()[:8] == PNG_MAGIC
    return matplotlib.image.imread(path).shape[:2]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, Path]:
    """One real small campaign (2 seeds x 2 scenarios of 3 s, one worker) with --plot: (report, csv, png)."""
    from tests.conftest import run_cli

    folder = tmp_path_factory.mktemp("cplot")
    (folder / "spec.yaml").write_text(SPEC)
    out_csv, out_png = folder / "runs.csv", folder / "runs.png"
    result = run_cli(["campaign", folder / "spec.yaml", "--csv", out_csv, "--plot", out_png, "--jobs", "1",
                      "--json"], cwd=folder)
    assert result.code == ExitStatus.OK, result.err
    return result.json(), out_csv, out_png


def test_a_campaign_writes_its_page_as_a_png(campaign: tuple[dict, Path, Path]) -> None:
    report, out_csv, out_png = campaign
    assert report["plot"] == str(out_png) and report["done"] == 4
    height, width = png_size(out_png)
    assert width == 1500 and 300 < height < 1500  # 15 in at 100 dpi; no vary: one row of panels
    assert len(list(csv.DictReader(out_csv.open()))) == 4


def test_the_plot_is_checked_before_any_run(cli, tmp_path: Path) -> None:
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    (tmp_path / "spec.png").symlink_to(spec)  # the spec under a plot's name
    for bad, needle in ((tmp_path / "spec.png", "same file as the input"),
                        (tmp_path / "page.jpg", ".png, .svg or .pdf"), (tmp_path / "page", "no suffix")):
        result = cli("campaign", spec, "--plot", bad, "--csv", tmp_path / "t.csv")
        assert result.code == ExitStatus.USAGE, result.err
        assert len(result.err.strip().splitlines()) == 1 and needle in result.err and "--plot" in result.err
        assert not (tmp_path / "t.csv").exists()  # refused before the first run
    assert spec.read_text() == SPEC
    (tmp_path / "old.png").write_bytes(b"keep")
    refused = cli("campaign", spec, "--plot", tmp_path / "old.png")
    assert refused.code == ExitStatus.USAGE and "--force" in refused.err
    assert (tmp_path / "old.png").read_bytes() == b"keep"
    same = cli("campaign", spec, "--csv", tmp_path / "x.png", "--plot", tmp_path / "x.png")
    assert same.code == ExitStatus.USAGE and len(same.err.strip().splitlines()) == 1


# --- the page's data, from rows -------------------------------------------------------------------------
def make_plan(text: str) -> Plan:
    """A Plan of a spec's text with no drive configs (the page reads only the spec)."""
    import yaml

    spec = CampaignSpec.model_validate(yaml.safe_load(text))
    return Plan(spec, tuple(spec.grid()), (), ".", ".")


def row(run: int, scenario: str, *, track: str = "purdue-gp", laps: tuple[float, ...] = (), rms: float = 0.1,
        off: int = 0, failed: bool = False, **varied: Any) -> dict[str, Any]:
    """A campaign row as run_one makes it (a failed one has None figures)."""
    out: dict[str, Any] = {"run": run, "track": track, "seed": run, "scenario": scenario, **varied}
    if failed:
        return {**out, **dict.fromkeys(FIGURES), "failed": True, "error": "RuntimeError: boom"}
    return {**out, "failed": False, "error": None, "ended": "laps", "laps_completed": len(laps),
            "lap_times_s": list(laps), "best_lap_s": min(laps, default=None), "off_track_events": off, "stops": 0,
            "stop_reasons": [], "rms_cross_track_error_m": rms, "max_cross_track_error_m": 3 * rms,
            "least_margin_m": 0.5, "sim_time_s": sum(laps), "wall_time_s": 0.1}


GRID = """\
mode: pursuit
tracks: [purdue-gp]
seeds: 0..2
faults: [none, gnss-dropout@20:2]
vary: {pursuit.kp: [1.5, 2.5]}
"""


def grid_rows() -> list[dict[str, Any]]:
    rng = np.random.default_rng(1)
    rows = []
    for i, (scenario, kp) in enumerate((s, k) for s in ("none", "gnss-dropout@20:2") for k in (1.5, 2.5)
                                       for _ in range(3)):
        laps = tuple(float(t) for t in np.round(80 + kp + rng.uniform(0, 2, 2), 3))
        rows.append(row(i, scenario, laps=laps, rms=float(rng.uniform(0.1, 0.3)), off=int(kp > 2 and i % 2),
                        **{"pursuit.kp": kp}))
    rows[4] = row(4, "none", failed=True, **{"pursuit.kp": 2.5})
    return rows


def test_the_page_data_is_the_rows_per_scenario_and_per_value() -> None:
    rows = grid_rows()
    data = plot.plot_data(rows, make_plan(GRID), planned=12, name="grid.yaml")
    assert list(data.groups) == ["none", "gnss-dropout@20:2"]
    for scenario, f in data.groups.items():
        ours = [r for r in rows if r["scenario"] == scenario]
        done = [r for r in ours if not r["failed"]]
        assert (f.runs, f.failed) == (len(ours), len(ours) - len(done))
        assert sorted(f.lap_times_s) == sorted(t for r in done for t in r["lap_times_s"])
        assert list(f.rms_cross_track_error_m) == [r["rms_cross_track_error_m"] for r in done]
        assert list(f.max_cross_track_error_m) == [r["max_cross_track_error_m"] for r in done]
        assert f.off_track_rate == pytest.approx(sum(r["off_track_events"] > 0 for r in done) / len(done), abs=1e-4)
    assert data.groups["none"].failed == 1 and len(data.groups["none"].lap_times_s) == 2 * 5
    assert list(data.by_value["pursuit.kp"]) == ["1.5", "2.5"]
    slow = data.by_value_group["pursuit.kp"]["gnss-dropout@20:2"]["2.5"]
    assert sorted(slow.lap_times_s) == sorted(t for r in rows[9:] for t in r["lap_times_s"])
    assert data.all.runs == 12 and data.all.failed == 1 and not data.interrupted
    assert "grid.yaml" in data.title and plot._header(data).startswith("12 of 12 runs, 1 failed, off track in ")


def test_several_tracks_are_grouped_per_track_and_scenario() -> None:
    plan = make_plan(GRID.replace("tracks: [purdue-gp]", "tracks: [purdue-gp, other.yaml]"))
    rows = [row(0, "none", laps=(80.0,), **{"pursuit.kp": 1.5}),
            row(1, "none", track="other.yaml", laps=(30.0,), **{"pursuit.kp": 1.5})]
    data = plot.plot_data(rows, plan, planned=24)
    assert list(data.groups) == ["purdue-gp: none", "other.yaml: none"]  # no row of gnss-dropout: left out
    assert [list(f.lap_times_s) for f in data.groups.values()] == [[80.0], [30.0]]
    assert list(data.by_value["pursuit.kp"]) == ["1.5"]


# --- pages nobody plans for: each renders, and says what it lacks -------------------------------------
def render(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, rows: list[dict[str, Any]], plan: Plan, planned: int,
           interrupted: bool = False) -> tuple[tuple[int, int], list[str]]:
    """The page of ``rows`` written to a PNG: (its size, every text on the figure)."""
    texts: list[str] = []
    real = plot.page

    def page(data: plot.PlotData) -> Any:
        fig = real(data)
        texts.extend(t.get_text() for t in fig.findobj(lambda o: hasattr(o, "get_text")))
        return fig

    monkeypatch.setattr(plot, "page", page)
    out = tmp_path / "page.png"
    out.write_bytes(plot.plot_bytes(rows, plan, planned, out, interrupted))
    return png_size(out), texts


def test_no_laps_and_no_finished_run_say_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plan = make_plan(SPEC)
    _, texts = render(monkeypatch, tmp_path, [row(0, "none"), row(1, "none", failed=True)], plan, 4)
    assert plot.NO_LAPS in texts and any("1 failed" in t for t in texts)
    _, texts = render(monkeypatch, tmp_path, [row(0, "none", failed=True)], plan, 4)
    assert texts.count(plot.NO_RUNS) == 2 and plot.NO_LAPS in texts
    _, texts = render(monkeypatch, tmp_path, [], plan, 4, interrupted=True)
    assert any("0 of 4 runs (interrupted)" in t for t in texts)


def test_many_scenarios_make_a_taller_page_with_every_label(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    faults = [f"gnss-dropout@{t}:2+imu-bias@0:0.0{t % 9 + 1}" for t in range(10, 26)]
    plan = make_plan(GRID.replace("faults: [none, gnss-dropout@20:2]", f"faults: [{', '.join(faults)}]"))
    rows = [row(i, s, laps=(80.0 + i % 5,), **{"pursuit.kp": (1.5, 2.5)[i % 2]}) for i, s in enumerate(faults * 2)]
    (height, width), texts = render(monkeypatch, tmp_path, rows, plan, 96)
    assert all(any(t.startswith(f"{s}\n2 runs") for t in texts) for s in faults)
    one = make_plan(GRID.replace("faults: [none, gnss-dropout@20:2]", "faults: [none]"))
    (small, _), _ = render(monkeypatch, tmp_path, [row(0, "none", laps=(80.0,), **{"pursuit.kp": 1.5})], one, 6)
    assert width == 1500 and height > small + 16 * 30  # about half an inch a scenario


def test_ctrl_c_writes_the_page_of_the_finished_rows(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from av4ev_cli.campaign import executors

    real, seen, pages = executors.run_one, [], []

    def interrupted_on_the_second(plan, run):
        if len(seen) == 1:
            raise KeyboardInterrupt
        seen.append(run.index)
        return real(plan, run)

    monkeypatch.setattr(executors, "run_one", interrupted_on_the_second)
    monkeypatch.setattr(plot, "page", lambda data, page=plot.page: pages.append(data) or page(data))
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC.replace("duration_s: 3", "duration_s: 1"))
    result = cli("campaign", spec, "--jobs", "1", "--plot", tmp_path / "part.png")
    assert result.code == ExitStatus.SIGINT and "1 of 4 runs finished" in result.err
    assert png_size(tmp_path / "part.png")[1] == 1500
    assert [(d.all.runs, d.planned, d.interrupted) for d in pages] == [(1, 4, True)]


def test_a_plot_that_breaks_does_not_lose_the_table(cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(data: plot.PlotData) -> Any:
        raise RuntimeError("a bug in the page")

    monkeypatch.setattr(plot, "page", broken)
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC.replace("seeds: 0..1", "seeds: [0]").replace("duration_s: 3", "duration_s: 1"))
    result = cli("campaign", spec, "--jobs", "1", "--csv", tmp_path / "t.csv", "--plot", tmp_path / "t.png")
    assert result.code == ExitStatus.FAILED and "a bug in the page" in result.err
    assert len(list(csv.DictReader((tmp_path / "t.csv").open()))) == 2 and not (tmp_path / "t.png").exists()
