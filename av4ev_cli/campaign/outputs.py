"""What a campaign writes, through :mod:`av4ev_cli.files`: the table (CSV, Parquet) and the grid's drive configs
(so that ``av4ev drive --config`` reruns a varied run)."""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from av4ev_cli.campaign.runs import Plan

PARQUET_HINT = "pip install 'av4ev[campaign]'"


def _cell(value: Any) -> Any:
    """A CSV cell: lists space-separated, None empty."""
    if value is None:
        return ""
    if isinstance(value, list):
        return " ".join(str(v) for v in value)
    return value


def csv_bytes(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> bytes:
    buf = io.StringIO()
    out = csv.writer(buf, lineterminator="\n")
    out.writerow(columns)
    for row in rows:
        out.writerow([_cell(row.get(c)) for c in columns])
    return buf.getvalue().encode("utf-8")


def parquet_bytes(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> bytes:
    """One Parquet table (lap times and stop reasons as list columns)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist([{c: row.get(c) for c in columns} for row in rows])
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def write_tables(rows: Sequence[dict[str, Any]], columns: Sequence[str], csv_path: Path | None,
                 parquet_path: Path | None, also: Sequence[tuple[Path, bytes]] = ()) -> None:
    """The table to each asked path, and ``also`` (the plot: (path, bytes)), all or none replaced (checked with
    check_output beforehand)."""
    from av4ev_cli.files import write_together

    out: list[tuple[Path, Any]] = list(also)
    if csv_path is not None:
        out.append((csv_path, csv_bytes(rows, columns)))
    if parquet_path is not None:
        out.append((parquet_path, parquet_bytes(rows, columns)))
    if out:
        write_together(out)


def config_paths(plan: Plan, folder: Path) -> list[Path]:
    """Where the grid's configs go: ``FOLDER/vary-<n>.yaml``, one per combination (none without ``vary``)."""
    return [folder / f"vary-{i + 1}.yaml" for i in range(len(plan.combos))] if plan.spec.vary else []


def config_text(plan: Plan, combo: int) -> str:
    """A combination's drive config as ``drive --config`` reads it: what differs from the defaults."""
    from av4ev_cli.config import dump_yaml
    from av4ev_cli.drive.drive_config import DriveConfig

    values = ", ".join(f"{k}={v}" for k, v in plan.combos[combo].items())
    body = DriveConfig.model_validate(plan.configs[combo]).model_dump(mode="json", exclude_defaults=True)
    return f"# av4ev campaign: {values}\n" + dump_yaml(body)


def check_configs(plan: Plan, folder: Path, inputs: Sequence[Path | None], force: bool) -> list[Path]:
    """The grid's config files that must be written (an existing one with the same text is kept)."""
    from av4ev_cli.files import check_output

    todo = []
    for i, path in enumerate(config_paths(plan, folder)):
        if path.is_file() and path.read_text(encoding="utf-8") == config_text(plan, i):
            continue
        check_output(path, inputs=inputs, force=force, make_folder=True, where=f"--configs {path}")
        todo.append(path)
    return todo


def write_configs(plan: Plan, folder: Path, todo: Sequence[Path]) -> None:
    from av4ev_cli.files import write_together

    texts = {p: config_text(plan, i).encode("utf-8") for i, p in enumerate(config_paths(plan, folder))}
    write_together([(p, texts[p]) for p in todo])
