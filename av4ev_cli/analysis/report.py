"""The lap table of one or more runs against a reference, as the documented keys of ``av4ev laps --json``
(docs/cli.md, docs/laps.md), in drive's words (``lap_time_s``, ``sector_times_s``, ``theoretical_best_s``).

The reference (``--reference``) is the fastest lap of the runs (``best``), the plan (``plan``: the race
line's speeds) or a lap of another run (``LOG[:LAP]``, its best lap without ``:LAP``). The delta of a lap at a
distance along the race line is its time there minus the reference's (s, + is slower).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.analysis.lap_table import Course, Lap, RunLaps
from av4ev_cli.drive.lap_delta import TimeProfile
from av4ev_cli.errors import InputError


@dataclass(frozen=True)
class ReferenceSpec:
    """``--reference`` parsed: kind ``best``, ``plan`` or ``log`` (``path``, ``lap``: None for its best)."""

    kind: str
    path: Path | None = None
    lap: int | None = None


def parse_reference(text: str) -> ReferenceSpec:
    """``best``, ``plan``, ``LOG`` or ``LOG:LAP``; InputError (``--reference``) otherwise."""
    value = (text or "").strip()
    if value in ("best", "plan"):
        return ReferenceSpec(value)
    if not value:
        raise InputError("expected best, plan, LOG or LOG:LAP, got nothing", "--reference")
    path, lap = value, None
    head, sep, tail = value.rpartition(":")
    if sep and tail.isdigit() and not Path(value).exists():
        path, lap = head, int(tail)
        if lap < 1:
            raise InputError(f"LAP counts from 1, got {lap}", "--reference")
    if not Path(path).is_file():
        raise InputError(f"expected best, plan, LOG or LOG:LAP (a log that exists), got {value!r}", "--reference")
    return ReferenceSpec("log", Path(path), lap)


@dataclass
class Reference:
    """What the laps are compared with: a time profile and what it is, in words and as keys."""

    profile: TimeProfile
    label: str
    keys: dict[str, Any]


def pick_lap(run: RunLaps, lap: int | None, where: str) -> Lap:
    """Lap ``lap`` (1 = the first timed) of ``run``, its best without; InputError when out of range."""
    if lap is None:
        return run.best
    if not 1 <= lap <= len(run.laps):
        raise InputError(f"lap {lap} is out of range: {run.trace.where} has {len(run.laps)} timed lap(s)", where)
    return run.laps[lap - 1]


def reference_of(spec: ReferenceSpec, runs: list[RunLaps], course: Course, other: RunLaps | None) -> Reference:
    """The reference profile: the plan, the fastest lap of ``runs``, or a lap of ``other`` (the LOG's run)."""
    if spec.kind == "plan":
        return Reference(course.plan, f"the plan ({course.plan.lap_time_s:.2f} s)",
                         {"kind": "plan", "lap_time_s": round(course.plan.lap_time_s, 3)})
    if spec.kind == "log":
        assert other is not None
        lap = pick_lap(other, spec.lap, "--reference")
    else:
        lap = min((r.best for r in runs), key=lambda lp: lp.lap_time_s)
    return Reference(lap.profile, f"lap {lap.number} of {Path(lap.source).name} ({lap.lap_time_s:.2f} s)",
                     {"kind": spec.kind, "source": lap.source, "lap": lap.number,
                      "lap_time_s": round(lap.lap_time_s, 3)})


def delta_s(lap: Lap, ref: Reference) -> np.ndarray:
    """The lap's delta (s, + slower) at each of its samples."""
    return lap.t_s - ref.profile.at(lap.d_m)


def lap_keys(lap: Lap, best_sectors: list[float], ref: Reference, plan_s: float) -> dict[str, Any]:
    """One lap's row of the table."""
    return {"lap": lap.number, "lap_time_s": round(lap.lap_time_s, 3),
            "sector_times_s": [round(v, 3) for v in lap.sector_times_s],
            "best_sectors": [len(best_sectors) > j and v == best_sectors[j] for j, v in enumerate(lap.sector_times_s)],
            "delta_s": round(lap.lap_time_s - ref.profile.lap_time_s, 3),
            "gap_to_plan_s": round(lap.lap_time_s - plan_s, 3),
            **lap.figures(), "interpolated": lap.interpolated,
            "gaps_s": [[round(a, 3), round(b, 3)] for a, b in lap.gaps_s]}


def run_keys(run: RunLaps, ref: Reference, plan_s: float) -> dict[str, Any]:
    """One run's part of the table: its laps, best lap, best sectors, theoretical best, out- and in-lap."""
    best_sectors = run.best_sectors_s()
    theo = run.theoretical_best_s()
    trace = run.trace
    return {"source": trace.where, "kind": trace.kind, "warning": trace.warning,
            "laps_completed": len(run.laps), "laps": [lap_keys(lap, best_sectors, ref, plan_s) for lap in run.laps],
            "best_lap": run.best.number, "best_lap_time_s": round(run.best.lap_time_s, 3),
            "best_sector_times_s": [round(v, 3) for v in best_sectors],
            "theoretical_best_s": None if theo is None else round(theo, 3),
            "partial_laps": [{"kind": p.kind, "from_s": round(p.start_s, 3), "to_s": round(p.end_s, 3)}
                             for p in run.partial],
            "watchdog_stops": len(trace.stops)}


def compare(runs: list[RunLaps]) -> dict[str, Any] | None:
    """Several runs: their best laps side by side, which is faster, by how much and in which sectors."""
    if len(runs) < 2:
        return None
    order = sorted(runs, key=lambda r: r.best.lap_time_s)
    fastest = order[0]
    out = []
    for r in order[1:]:
        sectors = None
        if len(r.best.sector_times_s) == len(fastest.best.sector_times_s):
            sectors = [round(a - b, 3) for a, b in zip(r.best.sector_times_s, fastest.best.sector_times_s,
                                                       strict=True)]
        out.append({"source": r.trace.where, "slower_by_s": round(r.best.lap_time_s - fastest.best.lap_time_s, 3),
                    "sector_differences_s": sectors})
    return {"fastest": fastest.trace.where, "best_lap_time_s": round(fastest.best.lap_time_s, 3), "others": out}


def comparison_lines(cmp: dict[str, Any]) -> list[str]:
    """The comparison in words, one line per slower run."""
    lines = []
    for o in cmp["others"]:
        where = ""
        if o["sector_differences_s"] is not None:
            where = "; sectors " + ", ".join(f"S{j + 1} {d:+.2f} s" for j, d in enumerate(o["sector_differences_s"]))
        fast, slow = Path(cmp["fastest"]).name, Path(o["source"]).name
        said = (f"{fast} and {slow} are level" if o["slower_by_s"] < 0.0005 else
                f"{fast} is faster than {slow} by {o['slower_by_s']:.3f} s")
        lines.append(f"{said} (best laps){where}")
    return lines


def table_keys(runs: list[RunLaps], course: Course, ref: Reference) -> dict[str, Any]:
    """``av4ev laps --json``: the track, sectors, plan, reference, every run and the comparison."""
    plan_s = course.plan.lap_time_s
    return {"track": course.track.name, "n_sectors": course.n_sectors,
            "sector_lines_m": [round(v, 3) for v in course.lines_m],
            "raceline_lap_time_s": round(plan_s, 3), "raceline_length_m": round(course.distance.length_m, 3),
            "reference": ref.keys, "runs": [run_keys(r, ref, plan_s) for r in runs], "comparison": compare(runs)}


def finite(v: float | None) -> bool:
    return v is not None and math.isfinite(v)
