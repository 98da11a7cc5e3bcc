"""A campaign from its request to its report, with no terminal (``av4ev campaign`` is the terminal):

    prepared = prepare(request, cwd, config_dir)     # the spec, the outputs and the extra checked (InputError)
    rows = []
    for row in prepared.rows():                      # as they finish (Ctrl-C: stop iterating)
        rows.append(row)
    report = finish(prepared, rows, interrupted=False)   # writes the table; the summary, worst runs, verdict
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from av4ev_cli.campaign.runs import Plan, Run


@dataclass(frozen=True)
class CampaignRequest:
    """What ``av4ev campaign`` is asked for (its options, parsed)."""

    spec_path: Path
    csv: Path | None = None
    parquet: Path | None = None
    configs_dir: Path | None = None  # where the grid's configs go (default: <spec stem>-configs beside the spec)
    jobs: int | None = None  # None: all cores
    dask: str | None = None  # tcp://HOST:8786
    fail_on: tuple[str, ...] = ()
    worst: int = 5
    force: bool = False
    plot: Path | None = None  # the page of lap times and cross-track errors (png, svg or pdf)


@dataclass
class Prepared:
    request: CampaignRequest
    plan: Plan
    runs: list[Run]
    configs: list[Path]  # the grid's config files (none without vary)
    configs_todo: list[Path] = field(default_factory=list)

    def rows(self) -> Generator[dict[str, Any], None, None]:
        """The rows as they finish, from the asked executor."""
        from av4ev_cli.campaign.executors import default_jobs, run_dask, run_local

        if self.request.dask is not None:
            return run_dask(self.plan, self.runs, self.request.dask)
        return run_local(self.plan, self.runs, self.request.jobs or default_jobs())


def prepare(request: CampaignRequest, cwd: Path, config_dir: Path) -> Prepared:
    """Everything checked before any run: the spec, the extra for --parquet/--dask, the outputs."""
    from av4ev_cli.campaign.executors import require_extra
    from av4ev_cli.campaign.outputs import check_configs, config_paths
    from av4ev_cli.campaign.runs import make_plan
    from av4ev_cli.campaign.spec import load_spec
    from av4ev_cli.files import check_output

    spec = load_spec(request.spec_path)
    plan = make_plan(spec, str(request.spec_path), cwd, config_dir)
    if request.parquet is not None:
        require_extra("pyarrow", "--parquet")
    if request.dask is not None:
        require_extra("dask.distributed", "--dask")
    inputs: list[Path | None] = [request.spec_path, spec.config]
    for flag, path in (("--csv", request.csv), ("--parquet", request.parquet), ("--plot", request.plot)):
        if path is not None:
            if flag == "--plot":
                from av4ev_cli.plotting import plot_format

                plot_format(path, f"--plot {path}")
            check_output(path, inputs=inputs, force=request.force, where=f"{flag} {path}")
            inputs.append(path)
    folder = request.configs_dir or request.spec_path.parent / f"{request.spec_path.stem}-configs"
    todo = check_configs(plan, folder, inputs, request.force)
    return Prepared(request, plan, plan.runs(), config_paths(plan, folder), todo)


def _plot(prepared: Prepared, rows: list[dict[str, Any]], interrupted: bool) -> bytes:
    from av4ev_cli.campaign.plot import plot_bytes

    request = prepared.request
    assert request.plot is not None
    return plot_bytes(rows, prepared.plan, len(prepared.runs), request.plot, interrupted, request.spec_path.name)


def finish(prepared: Prepared, rows: list[dict[str, Any]], interrupted: bool) -> dict[str, Any]:
    """The finished rows (sorted by run) written, with the plot; the report: counts, summary, worst runs,
    ``--fail-on``."""
    from av4ev_cli.campaign.outputs import write_configs, write_tables
    from av4ev_cli.campaign.summary import breaks, summarise, worst

    request, plan = prepared.request, prepared.plan
    rows = sorted(rows, key=lambda r: r["run"])
    try:
        also = [] if request.plot is None else [(request.plot, _plot(prepared, rows, interrupted))]
    except Exception:  # a bug in the plot: the rows are written all the same, then it is reported
        write_tables(rows, plan.columns, request.csv, request.parquet)
        raise
    write_tables(rows, plan.columns, request.csv, request.parquet, also)
    if prepared.configs_todo:
        write_configs(plan, prepared.configs[0].parent, prepared.configs_todo)
    broken = {rule: [r["run"] for r in rows if breaks(r, rule)] for rule in request.fail_on}
    return {"runs": len(prepared.runs), "done": len(rows), "failed": sum(bool(r["failed"]) for r in rows),
            "interrupted": interrupted, "summary": summarise(rows, plan),
            "worst": worst(rows, plan, prepared.configs, request.worst),
            "fail_on": broken, "ok": not any(broken.values()),
            "csv": None if request.csv is None else str(request.csv),
            "parquet": None if request.parquet is None else str(request.parquet),
            "plot": None if request.plot is None else str(request.plot),
            "configs": [str(p) for p in prepared.configs]}
