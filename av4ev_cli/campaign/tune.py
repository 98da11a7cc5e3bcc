"""A tune from its request to its report, with no terminal (``av4ev tune`` is the terminal):

    prepared = prepare(request, cwd, config_dir)   # spec, base config, outputs, the study opened (InputError)
    for done in optimise(prepared):                # a dict per finished trial (Ctrl-C: the batch marked failed)
        ...
    report = finish(prepared, interrupted=False)   # the best trial(s); -o and --plot written

A trial is the base drive config with the trial's ``params`` set, run over the spec's tracks x faults x seeds
by :func:`~av4ev_cli.campaign.runs.run_one` on the campaign's executors: the runs are a campaign's, only the
configs are the sampler's. Its value is the mean lap time over every lap of its runs (s, minimised); with
``multi`` also the least margin over its runs (m, maximised). Its constraints (feasible when all <= 0): the
off-track events, the stops, and the runs that failed or completed no lap. A trial with no lap at all (or, with
``multi``, no margin) is a failed trial in the study: never the best.
"""

from __future__ import annotations

import json
from collections.abc import Generator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from av4ev_cli.campaign.runs import Plan, Run
from av4ev_cli.campaign.tune_output import FIGURES_ATTR
from av4ev_cli.campaign.tune_spec import TuneSpec
from av4ev_cli.errors import InputError

INTERRUPTED_ATTR = "av4ev_interrupted"  # a trial stopped by Ctrl-C (failed, not counted in ``trials``)
SPEC_ATTR = "av4ev_spec"  # the study's user attribute: what its trials were run on (a resume must match)
CONSTRAINTS = ("off_track_events", "stops", "runs_without_a_lap")
OBJECTIVES = ("mean_lap_time_s", "least_margin_m")


@dataclass(frozen=True)
class TuneRequest:
    """What ``av4ev tune`` is asked for (its options, parsed)."""

    spec_path: Path
    output: Path | None = None  # -o: the best config as a drive config file
    plot: Path | None = None
    storage: str | None = None  # an Optuna storage URL (default: sqlite:///SPEC-tune.db beside the spec)
    study: str | None = None  # the study's name (default: the spec's stem)
    multi: bool = False
    jobs: int | None = None  # None: all cores
    dask: str | None = None
    batch: int = 1  # trials asked of the sampler at once (their runs go to the executor together)
    sampler_seed: int = 0
    force: bool = False


@dataclass
class Prepared:
    request: TuneRequest
    spec: TuneSpec
    base: Any  # the base DriveConfig
    plan: Plan  # the base plan (one combo: the base config); a batch's plan replaces its configs
    study: Any  # optuna.Study
    storage: str
    new_trials: int = 0

    def counted(self) -> int:
        """The trials that count towards ``trials``: finished ones (complete or failed), not interrupted ones."""
        from optuna.trial import TrialState

        return sum(1 for t in self.study.get_trials(deepcopy=False)
                   if t.state == TrialState.COMPLETE
                   or (t.state == TrialState.FAIL and not t.user_attrs.get(INTERRUPTED_ATTR)))


def default_storage(spec_path: Path) -> tuple[str, Path]:
    """``sqlite:///SPEC-tune.db`` beside the spec, and that file."""
    path = spec_path.parent / f"{spec_path.stem}-tune.db"
    return f"sqlite:///{path}", path


def _sqlite_file(url: str) -> Path | None:
    prefix = "sqlite:///"
    return Path(url[len(prefix):]) if url.startswith(prefix) and len(url) > len(prefix) else None


def prepare(request: TuneRequest, cwd: Path, config_dir: Path) -> Prepared:
    """Everything checked before any trial: the extra, the spec, the base config, the outputs; the study opened."""
    from av4ev_cli.campaign.executors import require_extra
    from av4ev_cli.campaign.runs import make_plan
    from av4ev_cli.campaign.tune_spec import check_params, load_tune_spec
    from av4ev_cli.drive.drive_config import DriveConfig
    from av4ev_cli.files import check_output, same_file

    require_extra("optuna", "av4ev tune")
    if request.dask is not None:
        require_extra("dask.distributed", "--dask")
    spec = load_tune_spec(request.spec_path)
    plan = make_plan(spec, str(request.spec_path), cwd, config_dir)
    base = DriveConfig.model_validate(plan.configs[0])
    check_params(spec, base, str(request.spec_path))
    inputs: list[Path | None] = [request.spec_path, None if spec.config is None else cwd / spec.config]
    storage, db = (request.storage, _sqlite_file(request.storage)) if request.storage else default_storage(
        request.spec_path)
    for inp in inputs:
        if db is not None and inp is not None and same_file(db, inp):
            raise InputError(f"is the input {inp}, expected an Optuna storage", f"--storage {storage}")
    if request.plot is not None:
        from av4ev_cli.plotting import plot_format

        plot_format(request.plot, f"--plot {request.plot}")
    for flag, path in (("-o", request.output), ("--plot", request.plot)):
        if path is not None:
            check_output(path, inputs=[*inputs, db], force=request.force, where=f"{flag} {path}")
            inputs.append(path)
    study = open_study(storage, request.study or request.spec_path.stem, request.multi, fingerprint(spec, base))
    prepared = Prepared(request, spec, base, plan, study, storage)
    study.sampler = make_sampler(spec, request.multi, request.sampler_seed + len(study.get_trials(deepcopy=False)))
    return prepared


def fingerprint(spec: TuneSpec, base: Any) -> dict[str, Any]:
    """What a study's trials mean: the spec but ``trials``, and the base config's values."""
    return {**spec.model_dump(mode="json", exclude={"trials"}), "config": base.model_dump(mode="json")}


def _quiet_optuna() -> None:
    import warnings

    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)


def open_study(storage: str, name: str, multi: bool, spec: dict[str, Any]) -> Any:
    """The study ``name`` in ``storage``, made or loaded; InputError if it was made for another spec or objective."""
    import optuna

    _quiet_optuna()
    directions: list[Any] = ["minimize", "maximize"] if multi else ["minimize"]
    where = f"--storage {storage}"
    try:
        study = optuna.create_study(storage=storage, study_name=name, directions=directions, load_if_exists=True,
                                    sampler=optuna.samplers.RandomSampler())
        known = study.user_attrs.get(SPEC_ATTR)
        if known is None:
            study.set_user_attr(SPEC_ATTR, json.loads(json.dumps(spec)))
    except Exception as exc:  # a bad URL, an unknown driver, a file that is no database: one line
        raise InputError(f"cannot open the Optuna storage ({_one_line(exc)})", where) from None
    if len(study.directions) != len(directions):
        raise InputError(f"study {name!r} was made {'with' if len(study.directions) == 2 else 'without'} --multi; "
                         "run it so again, or name another --study", where)
    if known is not None and known != json.loads(json.dumps(spec)):
        changed = sorted(k for k in set(known) | set(spec) if known.get(k) != json.loads(json.dumps(spec.get(k))))
        raise InputError(f"study {name!r} was run on another spec or base config (differs in {', '.join(changed)}); "
                         "put them back, or name another --study", where)
    return study


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    text = text.split(" (Background on this error")[0]
    return f"{type(exc).__name__}: {text[:300]}"


def constraints_of(trial: Any) -> Sequence[float]:
    """A finished trial's constraints (feasible when every one is <= 0), as :func:`_tell` set them."""
    return list(trial.constraints.values())


def make_sampler(spec: TuneSpec, multi: bool, seed: int) -> Any:
    """TPE (single objective) or NSGA-II (``multi``), seeded; both read the constraints :func:`_tell` sets
    (``Trial.set_constraint``, Optuna's way since 5.0 of what ``constraints_func`` did)."""
    import optuna

    if multi:
        population = min(50, max(2, spec.trials // 4))
        return optuna.samplers.NSGAIISampler(population_size=population, seed=seed)
    return optuna.samplers.TPESampler(seed=seed)


def batch_plan(prepared: Prepared, params: Sequence[dict[str, Any]]) -> Plan:
    """The base plan with one combo per trial: the base config with the trial's params set."""
    where = f"{prepared.request.spec_path}: params"
    configs = tuple(prepared.base.with_overrides(dict(p), where).model_dump() for p in params)
    return replace(prepared.plan, combos=tuple(dict(p) for p in params), configs=configs)


def run_rows(prepared: Prepared, plan: Plan, runs: Sequence[Run]) -> Generator[dict[str, Any], None, None]:
    """The rows of ``runs`` as they finish, from the asked executor."""
    from av4ev_cli.campaign.executors import default_jobs, run_dask, run_local

    if prepared.request.dask is not None:
        return run_dask(plan, runs, prepared.request.dask)
    return run_local(plan, runs, max(1, min(prepared.request.jobs or default_jobs(), len(runs))))


def trial_figures(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A trial's figures from its runs' rows: laps (s), off-track events, stops, least margin (m), failures."""
    done = [r for r in rows if not r["failed"]]
    laps = [t for r in done for t in r["lap_times_s"]]
    margins = [r["least_margin_m"] for r in done if r["least_margin_m"] is not None]
    errors = [r["error"] for r in rows if r["failed"]]
    return {"runs": len(rows), "failed_runs": len(errors), "laps": len(laps),
            "runs_without_a_lap": sum(1 for r in rows if r["failed"] or not r["lap_times_s"]),
            "mean_lap_time_s": round(sum(laps) / len(laps), 4) if laps else None,
            "off_track_events": sum(r["off_track_events"] for r in done), "stops": sum(r["stops"] for r in done),
            "least_margin_m": min(margins) if margins else None, "first_error": errors[0] if errors else None}


def _why_failed(figures: dict[str, Any], multi: bool) -> str | None:
    if figures["failed_runs"] == figures["runs"]:
        return f"every run failed ({figures['first_error']})"
    if figures["mean_lap_time_s"] is None:
        return "no run completed a lap"
    if multi and figures["least_margin_m"] is None:
        return "no run has a margin"
    return None


def _tell(prepared: Prepared, trial: Any, figures: dict[str, Any]) -> dict[str, Any]:
    """Store the trial's figures and constraints, then its values (or its failure); the trial's summary."""
    from optuna.trial import TrialState

    multi = prepared.request.multi
    trial.set_user_attr(FIGURES_ATTR, figures)
    why = _why_failed(figures, multi)
    if why is not None:
        trial.set_user_attr("failed_because", why)
        prepared.study.tell(trial, state=TrialState.FAIL)
    else:
        for name in CONSTRAINTS:  # feasible when every one is <= 0
            trial.set_constraint(name, float(figures[name]))
        values = [figures[o] for o in OBJECTIVES[:2 if multi else 1]]
        prepared.study.tell(trial, values)
    prepared.new_trials += 1
    return {"trial": trial.number, "params": dict(trial.params), **figures, "failed_because": why,
            "feasible": why is None and all(figures[c] <= 0 for c in CONSTRAINTS)}


def _interrupted(prepared: Prepared, trials: Sequence[Any]) -> None:
    """Trials asked but not finished (Ctrl-C): failed in the study, marked so (not counted in ``trials``)."""
    from optuna.trial import TrialState

    for trial in trials:
        try:
            trial.set_user_attr(INTERRUPTED_ATTR, True)
            prepared.study.tell(trial, state=TrialState.FAIL)
        except (RuntimeError, ValueError):  # already told (interrupted while its result was stored)
            continue


def optimise(prepared: Prepared) -> Generator[dict[str, Any], None, None]:
    """Run trials until the study has ``trials`` counted; a dict per finished trial (:func:`_tell`)."""
    from contextlib import closing

    ranges = prepared.spec.ranges()
    while (todo := prepared.spec.trials - prepared.counted()) > 0:
        trials = [prepared.study.ask() for _ in range(min(todo, max(1, prepared.request.batch)))]
        rows: dict[int, list[dict[str, Any]]] = {t.number: [] for t in trials}
        try:
            plan = batch_plan(prepared, [{k: r.suggest(t, k) for k, r in ranges.items()} for t in trials])
            runs = plan.runs()
            of_trial = {run.index: trials[run.combo].number for run in runs}
            with closing(run_rows(prepared, plan, runs)) as finished:
                for row in finished:
                    rows[of_trial[row["run"]]].append(row)
        except BaseException:
            _interrupted(prepared, trials)
            raise
        told = 0
        try:
            for trial in trials:
                summary = _tell(prepared, trial, trial_figures(sorted(rows[trial.number], key=lambda r: r["run"])))
                told += 1
                yield summary
        finally:  # closed (Ctrl-C) between two trials of a batch: the ones not stored are interrupted ones
            _interrupted(prepared, trials[told:])


def best_so_far(prepared: Prepared) -> float | None:
    """The least mean lap time (s) of the feasible trials so far (None: none yet)."""
    best = best_trials(prepared)
    return best[0].values[0] if best else None


def best_trials(prepared: Prepared) -> list[Any]:
    """The feasible best: ``[best trial]`` (or []), with ``multi`` the feasible Pareto front, fastest first."""
    study = prepared.study
    if not prepared.request.multi:
        try:
            return [study.best_trial]
        except ValueError:  # no complete (or no feasible) trial yet
            return []
    return sorted(study.best_trials, key=lambda t: (t.values[0], -t.values[1], t.number))


def describe(trial: Any) -> dict[str, Any]:
    """A trial as the report shows it: number, params, values and figures."""
    return {"trial": trial.number, "params": dict(trial.params), "values": list(trial.values),
            **trial.user_attrs.get(FIGURES_ATTR, {})}


def finish(prepared: Prepared, interrupted: bool) -> dict[str, Any]:
    """The report; the best config (-o) and the plot (--plot) written."""
    from av4ev_cli.campaign.tune_output import write_best

    request = prepared.request
    best = best_trials(prepared)
    notes: list[str] = []
    if request.output is not None and best:
        write_best(prepared, best[0], request.output)
    if request.plot is not None:
        from av4ev_cli.campaign.tune_plot import write_plot

        notes = write_plot(prepared.study, request.multi, request.plot)
    trials = prepared.study.get_trials(deepcopy=False)
    return {"study": prepared.study.study_name, "storage": prepared.storage, "multi": request.multi,
            "trials": prepared.spec.trials, "counted": prepared.counted(), "new": prepared.new_trials,
            "complete": sum(t.state.name == "COMPLETE" for t in trials),
            "feasible": sum(t.state.name == "COMPLETE" and all(c <= 0 for c in constraints_of(t)) for t in trials),
            "interrupted": interrupted, "best": describe(best[0]) if best else None,
            "pareto": [describe(t) for t in best] if request.multi else None,
            "output": str(request.output) if request.output is not None and best else None,
            "plot": None if request.plot is None else str(request.plot), "plot_notes": notes,
            "ok": bool(best)}
