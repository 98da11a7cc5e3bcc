"""The best trial of a tune as a drive config file that ``av4ev drive --config`` reads: the base config with the
trial's params set (what differs from drive's defaults), the trial's figures in comments above it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

FIGURES_ATTR = "av4ev_figures"  # a trial's user attribute in the study: its figures (tune.trial_figures)


def _num(value: Any, unit: str = "") -> str:
    return "-" if value is None else f"{value:g}{unit}"


def best_config_text(prepared: Any, trial: Any) -> str:
    """The file's text: ``# av4ev tune`` comments (study, trial, figures, params), then the config's YAML."""
    from av4ev_cli.config import dump_yaml

    spec, request = prepared.spec, prepared.request
    f = trial.user_attrs.get(FIGURES_ATTR, {})
    which = "the fastest feasible trial of the Pareto front" if request.multi else "the best feasible trial"
    params = ", ".join(f"{k}={v!r}" for k, v in trial.params.items())
    config = prepared.base.with_overrides(dict(trial.params), f"{request.spec_path}: params")
    body = config.model_dump(mode="json", exclude_defaults=True)
    lines = [f"# av4ev tune {request.spec_path}: {which} of study {prepared.study.study_name!r} ({prepared.storage})",
             f"# trial {trial.number}: mean lap time {_num(f.get('mean_lap_time_s'), ' s')} over {f.get('laps')} "
             f"laps, off-track events {f.get('off_track_events')}, stops {f.get('stops')}, "
             f"least margin {_num(f.get('least_margin_m'), ' m')}",
             f"# runs {f.get('runs')} ({', '.join(spec.tracks)} x {len(spec.faults)} scenarios x "
             f"{len(spec.seeds)} seeds, {spec.mode}, laps {spec.laps})",
             f"# params: {params}",
             f"# base config: {spec.config if spec.config is not None else 'drive defaults'}"]
    return "\n".join(lines) + "\n" + (dump_yaml(body) if body else "{}\n")


def write_best(prepared: Any, trial: Any, path: Path) -> None:
    """The best config to ``path`` (checked with check_output before the first trial)."""
    from av4ev_cli.files import atomic_write_text

    atomic_write_text(path, best_config_text(prepared, trial))
