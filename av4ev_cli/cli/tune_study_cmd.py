"""``av4ev tune``: Optuna over ranges of drive config keys, each trial a campaign's runs of the trial's config;
the best config as a drive config file. The work is :mod:`av4ev_cli.campaign.tune`'s."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import FORCE, JSON
from av4ev_cli.errors import ExitStatus, InputError


def tune(
    spec: Path = typer.Argument(..., metavar="SPEC.yaml", dir_okay=False, help="The tune spec (docs/tune.md)."),
    output: Path = typer.Option(None, "-o", "--output", metavar="FILE.yaml", dir_okay=False,
                                help="Write the best trial's drive config (for drive --config), its figures in "
                                     "comments."),
    plot: Path = typer.Option(None, "--plot", metavar="OUT.png", dir_okay=False,
                              help="One page: the optimisation history, the Pareto front (--multi), the "
                                   "parameters' importance."),
    storage: str = typer.Option(None, "--storage", metavar="URL",
                                help="An Optuna storage URL (default: sqlite:///SPEC-tune.db beside the spec)."),
    study: str = typer.Option(None, "--study", metavar="NAME", help="The study's name (default: the spec's stem)."),
    multi: bool = typer.Option(False, "--multi", help="NSGA-II: the Pareto front of lap time against least margin."),
    jobs: int = typer.Option(None, "--jobs", metavar="N", min=1, help="Worker processes (default: all cores)."),
    dask: str = typer.Option(None, "--dask", metavar="tcp://HOST:8786",
                             help="Run the trials' runs on this Dask distributed scheduler instead."),
    batch: int = typer.Option(1, "--batch", metavar="N", min=1,
                              help="Trials asked of the sampler at once, their runs run together."),
    sampler_seed: int = typer.Option(0, "--sampler-seed", metavar="N", min=0, help="Seed of the sampler."),
    force: bool = FORCE,
    json_out: bool = JSON,
) -> int:
    """Tune drive config keys with Optuna over a spec's simulated runs; write the best config.

    Examples:
      av4ev tune gains.yaml -o best.yaml
      av4ev tune gains.yaml --multi --plot study.png --json
    """
    from av4ev_cli.campaign.tune import TuneRequest, finish, prepare

    env = get_env()
    if dask is not None and jobs is not None:
        raise InputError("--jobs is for local workers; a Dask cluster has its own", "--jobs")
    request = TuneRequest(spec, output, plot, storage, study, multi, jobs, dask, batch, sampler_seed, force)
    prepared = prepare(request, env.cwd or Path.cwd(), env.config_dir)
    try:
        _collect(env, prepared)
    except KeyboardInterrupt:
        report = finish(prepared, interrupted=True)
        env.warn(f"interrupted: {report['new']} trials finished here, {report['counted']} of {report['trials']} "
                 f"in {report['storage']} (run again to go on)")
        raise
    report = finish(prepared, interrupted=False)
    if json_out:
        env.print_json(report)
    else:
        _print(env, report)
    if not report["ok"]:
        env.warn("no feasible trial (every trial went off the track, stopped, or has a run without a lap)"
                 + ("; no config written" if output is not None else ""))
    return ExitStatus.OK if report["ok"] else ExitStatus.FAILED


def _line(t: dict[str, Any]) -> str:
    """A finished trial, one line."""
    params = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in t["params"].items())
    if t.get("failed_because"):
        return f"trial {t['trial']} ({params}): failed: {t['failed_because']}"
    margin = "-" if t["least_margin_m"] is None else f"{t['least_margin_m']:.3f} m"
    return (f"trial {t['trial']} ({params}): lap {t['mean_lap_time_s']:.3f} s over {t['laps']} laps, off track "
            f"{t['off_track_events']}, stops {t['stops']}, no lap {t['runs_without_a_lap']}, least margin {margin}")


def _done(t: dict[str, Any]) -> str:
    """A trial just finished: its line, marked when infeasible."""
    return _line(t) + ("" if t["feasible"] or t["failed_because"] else " (infeasible)")


def _collect(env: Environment, prepared: Any) -> None:
    """Run the trials: a progress bar (trials done, best so far) on a terminal, a line per trial elsewhere."""
    from contextlib import closing

    from av4ev_cli.campaign.tune import optimise

    with closing(optimise(prepared)) as trials:  # closed at once on Ctrl-C: the trials in progress marked so
        if not env.is_terminal:
            for t in trials:
                env.info(_done(t))
            return
        _with_bar(env, prepared, trials)


def _with_bar(env: Environment, prepared: Any, trials: Any) -> None:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from av4ev_cli.campaign.tune import best_so_far

    with Progress("{task.description}", BarColumn(), MofNCompleteColumn(), "best {task.fields[best]}",
                  TimeElapsedColumn(), console=env.console, transient=True) as bar:
        task = bar.add_task("trials", total=prepared.spec.trials, completed=prepared.counted(), best="-")
        for t in trials:
            best = best_so_far(prepared)
            bar.update(task, completed=prepared.counted(), best="-" if best is None else f"{best:.3f} s")
            bar.console.print(_done(t), markup=False, highlight=False)


def _print(env: Environment, report: dict[str, Any]) -> None:
    env.info(f"study {report['study']!r} in {report['storage']}: {report['counted']} of {report['trials']} trials "
             f"({report['new']} new), {report['complete']} complete, {report['feasible']} feasible")
    best = report["pareto"] if report["multi"] else ([report["best"]] if report["best"] else [])
    if best:
        env.info("Pareto front (fastest first):" if report["multi"] else "Best trial:")
    for t in best:
        env.info("  " + _line(t))
    if report["output"]:
        env.info(f"wrote {report['output']}: trial {report['best']['trial']} "
                 f"({'the fastest feasible of the Pareto front' if report['multi'] else 'the best'})")
    if report["plot"]:
        env.info(f"wrote {report['plot']}")
    for note in report["plot_notes"]:
        env.info(f"  plot: {note}")
