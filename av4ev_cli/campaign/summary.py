"""A campaign's rows read: the summary per scenario and per varied value, the worst runs with the ``av4ev drive``
command line that reruns each, and the ``--fail-on`` gate."""

from __future__ import annotations

import shlex
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.campaign.runs import Plan, Run
from av4ev_cli.campaign.spec import scenario_faults


def off_track_rate(rows: Sequence[dict[str, Any]]) -> float | None:
    """Runs with an off-track event over the finished runs (failed rows left out); None with none finished."""
    done = [r for r in rows if not r["failed"]]
    return round(sum(r["off_track_events"] > 0 for r in done) / len(done), 4) if done else None


def _group(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Off-track rate (runs with an off-track event / finished runs), stop reasons (runs naming each), laps (s)."""
    done = [r for r in rows if not r["failed"]]
    laps = np.array([t for r in done for t in r["lap_times_s"]], dtype=float)
    reasons = Counter(reason for r in done for reason in r["stop_reasons"])

    def lap(q: float | None) -> float | None:
        if not len(laps):
            return None
        return round(float(laps.mean() if q is None else np.percentile(laps, q)), 3)

    return {"runs": len(rows), "failed": len(rows) - len(done),
            "off_track_rate": off_track_rate(rows),
            "stop_reasons": dict(sorted(reasons.items())), "laps": int(len(laps)),
            "lap_time_mean_s": lap(None), "lap_time_p5_s": lap(5), "lap_time_p95_s": lap(95)}


def summarise(rows: Sequence[dict[str, Any]], plan: Plan) -> dict[str, Any]:
    """``all``, ``by_scenario`` {scenario: figures} and ``by_value`` {key: {value: figures}} of the varied keys."""
    by_scenario = {s: _group([r for r in rows if r["scenario"] == s]) for s in plan.spec.faults
                   if any(r["scenario"] == s for r in rows)}
    by_value = {key: {str(v): _group([r for r in rows if r[key] == v]) for v in values
                      if any(r[key] == v for r in rows)}
                for key, values in plan.spec.vary.items()}
    return {"all": _group(rows), "by_scenario": by_scenario, "by_value": by_value}


def _badness(row: dict[str, Any]) -> tuple[Any, ...]:
    """Sort key, worst first: failed, off-track events, stops, least margin, slowest best lap."""
    if row["failed"]:
        return (0, 0, 0, 0.0, 0.0, row["run"])
    margin = row["least_margin_m"] if row["least_margin_m"] is not None else float("inf")
    best = row["best_lap_s"] if row["best_lap_s"] is not None else float("inf")
    return (1, -row["off_track_events"], -row["stops"], margin, -best, row["run"])


def drive_command(plan: Plan, run: Run, configs: Sequence[Path]) -> str:
    """The ``av4ev drive`` command line that reruns ``run`` (``configs``: the grid's config files)."""
    spec = plan.spec
    words = ["av4ev", "drive", "--mode", spec.mode, "--track", run.track, "--laps", str(spec.laps)]
    if spec.duration_s is not None:
        words += ["--duration", f"{spec.duration_s:g}"]
    words += ["--seed", str(run.seed)]
    if spec.vehicle != "av4ev-gokart":
        words += ["--vehicle", spec.vehicle]
    config = configs[run.combo] if configs else spec.config
    if config is not None:
        words += ["--config", str(config)]
    for fault in scenario_faults(run.scenario):
        words += ["--sim-fault", fault]
    return shlex.join(words)


def worst(rows: Sequence[dict[str, Any]], plan: Plan, configs: Sequence[Path], n: int) -> list[dict[str, Any]]:
    """The ``n`` worst rows, each with its ``command``."""
    runs = {r.index: r for r in plan.runs()}
    return [{**row, "command": drive_command(plan, runs[row["run"]], configs)}
            for row in sorted(rows, key=_badness)[:n]]


def breaks(row: dict[str, Any], rule: str) -> bool:
    """Whether a row breaks ``--fail-on rule``; a failed run breaks every rule (nothing vouches for it)."""
    if row["failed"]:
        return True
    if rule == "off-track":
        return bool(row["off_track_events"])
    if rule == "stop":
        return bool(row["stops"])
    return any("geofence" in reason for reason in row["stop_reasons"])
