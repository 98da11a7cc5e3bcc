"""The runs of a campaign: the matrix expanded, and one run as a pure function of what it is given.

A :class:`Run` is (track, seed, scenario, varied values); :func:`run_one` drives it headless in the simulator
through the same session code as ``av4ev drive`` (:func:`~av4ev_cli.session.drive_files.open_drive_files`,
:func:`~av4ev_cli.session.drive_session.build_drive_session`), with no log and no live view, and returns its
row. A run that raises or times out is a row marked failed with its error. Everything a worker needs is in the
:class:`Plan` and the :class:`Run` (both picklable), so any executor gives the same table.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from av4ev_cli.campaign.spec import CampaignSpec, Value, scenario_faults
from av4ev_cli.drive.race_line import RaceLine
from av4ev_cli.errors import InputError
from av4ev_cli.track import Track

# the columns of every row, in order; the varied keys come after ``scenario``
HEAD = ("run", "track", "seed", "scenario")
FIGURES = ("failed", "error", "ended", "laps_completed", "lap_times_s", "best_lap_s", "off_track_events", "stops",
           "stop_reasons", "rms_cross_track_error_m", "max_cross_track_error_m", "least_margin_m", "sim_time_s",
           "wall_time_s")


@dataclass(frozen=True)
class Run:
    """One run of the matrix; ``combo``: the index of its varied values in :attr:`Plan.combos`."""

    index: int
    track: str
    seed: int
    scenario: str
    combo: int


@dataclass(frozen=True)
class Plan:
    """What every run shares: the spec, the drive configs of the grid (dumped), where names are looked up, and
    what :func:`make_plan` prepared once for every run: the tracks and their race lines (by track and speed cap)."""

    spec: CampaignSpec
    combos: tuple[dict[str, Value], ...]
    configs: tuple[dict[str, Any], ...]  # DriveConfig.model_dump() of each combo
    cwd: str
    config_dir: str
    # (track, speed cap m/s) -> race line and its source; a run prepares what is not here (a tune's other caps)
    lines: dict[tuple[str, float], tuple[RaceLine, str]] = field(default_factory=dict)
    tracks: dict[str, Track] = field(default_factory=dict)

    @property
    def columns(self) -> tuple[str, ...]:
        return (*HEAD, *self.spec.vary, *FIGURES)

    def runs(self) -> list[Run]:
        """The matrix: tracks x scenarios x grid x seeds, numbered from 0 in that order."""
        spec, out = self.spec, list[Run]()
        for track in spec.tracks:
            for scenario in spec.faults:
                for combo in range(len(self.combos)):
                    first = len(out)
                    out += [Run(first + i, track, seed, scenario, combo) for i, seed in enumerate(spec.seeds)]
        return out


def make_plan(spec: CampaignSpec, where: str, cwd: Path, config_dir: Path) -> Plan:
    """The grid's configs (the base with each combination set), checked; the tracks opened and their race lines
    prepared once per track and speed cap, for every run (InputError)."""
    from av4ev_cli.drive.drive_config import load_drive_config
    from av4ev_cli.drive.race_line import race_line_for
    from av4ev_cli.resources import SearchPath, open_track, open_vehicle
    from av4ev_cli.session.drive_files import speed_cap_mps

    base = load_drive_config(None if spec.config is None else _from(cwd, spec.config))
    combos = tuple(spec.grid())
    cfgs = [base.with_overrides(dict(c), f"{where}: vary") for c in combos]
    vehicle = open_vehicle(spec.vehicle, SearchPath.default("calibrations", cwd, config_dir))
    lines: dict[tuple[str, float], tuple[RaceLine, str]] = {}
    tracks = {name: open_track(name, SearchPath.default("tracks", cwd, config_dir)) for name in spec.tracks}
    for name, track in tracks.items():
        for cap_mps in sorted({speed_cap_mps(None, cfg, vehicle) for cfg in cfgs}):
            lines[(name, cap_mps)] = race_line_for(track, vehicle, None, cap_mps)
    return Plan(spec, combos, tuple(c.model_dump() for c in cfgs), str(cwd), str(config_dir), lines, tracks)


def _from(cwd: Path, path: Path) -> Path:
    return path if path.is_absolute() else cwd / path


def run_one(plan: Plan, run: Run) -> dict[str, Any]:
    """The row of ``run``: a headless simulated drive; a failed row (``error``) if it raised or timed out."""
    started = time.monotonic()
    row: dict[str, Any] = {"run": run.index, "track": run.track, "seed": run.seed, "scenario": run.scenario,
                           **plan.combos[run.combo]}
    try:
        summary, least_margin_m = _drive(plan, run, started)
        row.update(_figures(summary, least_margin_m))
    except Exception as exc:  # a failed run is a row; the campaign goes on
        row.update({k: None for k in FIGURES})
        row.update(failed=True, error=_one_line(exc))
    row["wall_time_s"] = round(time.monotonic() - started, 3)
    return row


class Timeout(Exception):
    """A run took longer than the spec's ``timeout_s`` (wall clock)."""


def _drive(plan: Plan, run: Run, started: float) -> tuple[dict[str, Any], float]:
    """The run through drive's session, headless; (its summary, the footprint's least margin m)."""
    from av4ev_cli.drive.drive_config import DriveConfig
    from av4ev_cli.resources import Kind, SearchPath
    from av4ev_cli.session.drive_files import open_drive_files
    from av4ev_cli.session.drive_request import DriveRequest, Headless
    from av4ev_cli.session.drive_session import build_drive_session

    spec, cwd, config_dir = plan.spec, Path(plan.cwd), Path(plan.config_dir)

    def search(kind: Kind) -> SearchPath:
        return SearchPath.default(kind, cwd, config_dir)

    request = DriveRequest(spec.mode, "sim", run.track, vehicle=spec.vehicle, laps=spec.laps,
                           duration_s=spec.duration_s, seed=run.seed, sim_faults=scenario_faults(run.scenario))
    operator = Headless()
    files = open_drive_files(request, search, operator, DriveConfig.model_validate(plan.configs[run.combo]),
                             plan.tracks.get(run.track))
    deadline = math.inf if spec.timeout_s is None else started + spec.timeout_s
    line = plan.lines.get((run.track, files.cap_mps))
    with build_drive_session(request, files, None, operator, line) as session:
        result = session.run(should_stop=lambda: time.monotonic() > deadline)
    if result.summary["ended"] == "interrupted":
        raise Timeout(f"timed out after {spec.timeout_s:g} s (timeout_s)")
    return result.summary, result.least_margin_m


def _figures(summary: dict[str, Any], least_margin_m: float) -> dict[str, Any]:
    laps = summary["lap_times_s"]
    return {"failed": False, "error": None, "ended": summary["ended"], "laps_completed": summary["laps_completed"],
            "lap_times_s": laps, "best_lap_s": min(laps) if laps else None,
            "off_track_events": summary["off_track_events"], "stops": len(summary["stops"]),
            "stop_reasons": sorted({s["reason"] for s in summary["stops"]}),
            "rms_cross_track_error_m": summary["rms_cross_track_error_m"],
            "max_cross_track_error_m": summary["max_cross_track_error_m"],
            "least_margin_m": round(least_margin_m, 4) if math.isfinite(least_margin_m) else None,
            "sim_time_s": summary["sim_time_s"]}


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, (InputError, Timeout)) else f"{type(exc).__name__}: {text}"
