"""``av4ev campaign``: the runs of a spec's matrix, each a headless simulated ``drive``, on worker processes or a
Dask cluster; the table, the summary, the worst runs. The work is :mod:`av4ev_cli.campaign.campaign`'s."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from av4ev_cli.campaign.spec import FAIL_ON
from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import FORCE, JSON, PLOT
from av4ev_cli.errors import ExitStatus, InputError


def campaign(
    spec: Path = typer.Argument(..., metavar="SPEC.yaml", dir_okay=False, help="The campaign spec (docs/campaign.md)."),
    csv: Path = typer.Option(None, "--csv", metavar="FILE.csv", dir_okay=False, help="The table, one row per run."),
    parquet: Path = typer.Option(None, "--parquet", metavar="FILE.parquet", dir_okay=False,
                                 help="The table as Parquet (the campaign extra)."),
    jobs: int = typer.Option(None, "--jobs", metavar="N", min=1, help="Worker processes (default: all cores)."),
    dask: str = typer.Option(None, "--dask", metavar="tcp://HOST:8786",
                             help="Run on this Dask distributed scheduler instead (the campaign extra)."),
    fail_on: list[str] = typer.Option(None, "--fail-on", metavar="off-track|stop|geofence",
                                      help="Exit 1 if any run goes off the track, stops, or breaches the geofence "
                                           "(or fails). Repeatable."),
    worst: int = typer.Option(5, "--worst", metavar="N", min=0, help="How many worst runs to list."),
    configs: Path = typer.Option(None, "--configs", metavar="DIR", file_okay=False,
                                 help="Where the vary grid's drive configs go (default: SPEC-configs/ beside the spec)."),
    plot: Path = PLOT,
    force: bool = FORCE,
    json_out: bool = JSON,
) -> int:
    """Run a matrix of simulated drives (tracks x faults x vary grid x seeds): is a config safe, which gains are best.

    Examples:
      av4ev campaign safety.yaml --csv runs.csv
      av4ev campaign safety.yaml --csv runs.csv --plot runs.png
      av4ev campaign safety.yaml --parquet runs.parquet --fail-on off-track --fail-on stop
      av4ev campaign safety.yaml --dask tcp://10.0.0.5:8786 --json
    """
    from av4ev_cli.campaign.campaign import CampaignRequest, finish, prepare

    env = get_env()
    for rule in fail_on or ():
        if rule not in FAIL_ON:
            raise InputError(f"expected one of {', '.join(FAIL_ON)}, got {rule!r}", "--fail-on")
    if dask is not None and jobs is not None:
        raise InputError("--jobs is for local workers; a Dask cluster has its own", "--jobs")
    request = CampaignRequest(spec, csv, parquet, configs, jobs, dask, tuple(dict.fromkeys(fail_on or ())), worst,
                              force, plot)
    prepared = prepare(request, env.cwd or Path.cwd(), env.config_dir)
    rows: list[dict[str, Any]] = []
    try:
        _collect(env, prepared, rows)
    except KeyboardInterrupt:
        report = finish(prepared, rows, interrupted=True)
        env.warn(f"interrupted: {len(rows)} of {report['runs']} runs finished, written")
        raise
    report = finish(prepared, rows, interrupted=False)
    if json_out:
        env.print_json(report)
    else:
        _print(env, report)
    return ExitStatus.OK if report["ok"] else ExitStatus.FAILED


def _collect(env: Environment, prepared: Any, rows: list[dict[str, Any]]) -> None:
    """Append the rows as they finish, under a progress bar (runs done, failures, time left) on a terminal."""
    from contextlib import closing

    with closing(prepared.rows()) as finished:  # closed at once on Ctrl-C: the runs not started are cancelled
        if not env.is_terminal:
            rows.extend(finished)
            return
        _with_bar(env, finished, len(prepared.runs), rows)


def _with_bar(env: Environment, finished: Any, total: int, rows: list[dict[str, Any]]) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("{task.description}", BarColumn(), MofNCompleteColumn(), "failed {task.fields[failed]}",
                  TimeRemainingColumn(), console=env.console, transient=True) as bar:
        task = bar.add_task("runs", total=total, failed=0)
        failed = 0
        for row in finished:
            rows.append(row)
            failed += bool(row["failed"])
            bar.update(task, advance=1, failed=failed)


def _figures(name: str, g: dict[str, Any]) -> str:
    laps = ("no laps" if g["lap_time_mean_s"] is None else
            f"lap {g['lap_time_mean_s']:.3f} s (p5 {g['lap_time_p5_s']:.3f}, p95 {g['lap_time_p95_s']:.3f})")
    rate = "-" if g["off_track_rate"] is None else f"{100 * g['off_track_rate']:.1f} %"
    stops = ", ".join(f"{k} {v}" for k, v in g["stop_reasons"].items()) or "none"
    return f"  {name}: {g['runs']} runs, {g['failed']} failed, off track {rate}, stops: {stops}, {laps}"


def _print(env: Environment, report: dict[str, Any]) -> None:
    s = report["summary"]
    env.info(f"{report['done']} of {report['runs']} runs, {report['failed']} failed")
    env.info(_figures("all", s["all"]))
    env.info("By scenario:")
    for name, g in s["by_scenario"].items():
        env.info(_figures(name, g))
    for key, values in s["by_value"].items():
        env.info(f"By {key}:")
        for value, g in values.items():
            env.info(_figures(value, g))
    if report["worst"]:
        env.info("Worst runs (rerun with the command):")
    for row in report["worst"]:
        what = row["error"] if row["failed"] else (
            f"off track {row['off_track_events']}, stops {row['stops']}, least margin {row['least_margin_m']} m")
        env.info(f"  run {row['run']}: {what}\n    {row['command']}")
    if report["plot"] is not None:
        env.info(f"plot written to {report['plot']}")
    for rule, runs in report["fail_on"].items():
        if runs:
            env.info(f"--fail-on {rule}: {len(runs)} runs break it (first: {runs[:5]})")
