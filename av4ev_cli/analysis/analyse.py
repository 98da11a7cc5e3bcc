"""``av4ev laps`` without the terminal: the sources probed, the track and race line chosen, every run split
into laps, the reference resolved and the table made (:func:`analyse`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from av4ev_cli.analysis.lap_table import Course, RunLaps, split_laps
from av4ev_cli.analysis.report import Reference, ReferenceSpec, parse_reference, reference_of, table_keys
from av4ev_cli.analysis.runs import Probe, logged_track, probe, read_run
from av4ev_cli.errors import InputError
from av4ev_cli.resources import SearchPath, open_track, open_vehicle
from av4ev_cli.track import Track

DEFAULT_VEHICLE = "av4ev-gokart"


@dataclass
class LapsRequest:
    """What ``av4ev laps`` was asked: sources, track, race line, reference, sectors (None: the track's or
    thirds; N: N equal sectors), vehicle and speed cap of the plan (None: the log's, else the vehicle's)."""

    sources: list[Path]
    track: str | None = None
    raceline: Path | None = None
    reference: str = "best"
    sectors: int | None = None
    vehicle: str | None = None
    max_speed_mps: float | None = None
    topics: dict[str, str] = field(default_factory=dict)  # a recording's topics by role (--topic gnss=/name)


@dataclass
class Analysis:
    """The result: the course, every run's laps, the reference and the table's keys; ``warnings`` to show."""

    course: Course
    runs: list[RunLaps]
    reference: Reference
    keys: dict[str, Any]
    warnings: list[str] = field(default_factory=list)


def parse_sectors(text: str) -> int | None:
    """``--sectors``: ``track`` (the track's sectors: block, else thirds) -> None, or a count N >= 1."""
    value = (text or "").strip().lower()
    if value == "track":
        return None
    if value.isdigit() and 1 <= int(value) <= 100:
        return int(value)
    raise InputError(f"expected track or a number of sectors from 1 to 100, got {text!r}", "--sectors")


def _track(req: LapsRequest, probes: list[Probe], tracks: SearchPath) -> Track:
    """--track, else the track of the first drive log: the file it carries, else the one its metadata names."""
    if req.track is not None:
        return open_track(req.track, tracks)
    first = next((p for p in probes if p.meta is not None), None)
    carried = logged_track(first.path) if first is not None else None
    if carried is not None:
        return carried
    named = first.meta.get("track") if first is not None and first.meta is not None else None
    if named is None:
        raise InputError("needed: a GNSS recording does not say which track it was made on", "--track")
    return open_track(named, tracks)


def _course(req: LapsRequest, probes: list[Probe], tracks: SearchPath, calibrations: SearchPath) -> Course:
    """The track, the race line (--raceline, the track's, else optimised as drive does) and the plan's cap."""
    from av4ev_cli.drive.laps import sector_lines_m
    from av4ev_cli.drive.race_line import race_line_for

    track = _track(req, probes, tracks)
    meta = next((p.meta for p in probes if p.meta is not None), {})
    vehicle = open_vehicle(req.vehicle or meta.get("vehicle") or DEFAULT_VEHICLE, calibrations)
    cap = req.max_speed_mps
    if cap is None:
        try:
            cap = float(meta["max_speed_mps"])
        except (KeyError, ValueError):
            cap = vehicle.max_speed_mps
    raceline = req.raceline
    if raceline is None and meta.get("raceline_source") not in (None, "track", "optimised"):
        logged = Path(meta["raceline_source"])
        raceline = logged if logged.is_file() else None
    line, _ = race_line_for(track, vehicle, raceline, cap)
    lines = None if req.sectors is None else sector_lines_m(track, req.sectors)
    return Course(track, line, lines, cap)


def analyse(req: LapsRequest, tracks: SearchPath, calibrations: SearchPath) -> Analysis:
    """Every source split into laps against the reference; InputError (exit 2) for an unreadable input,
    WorkFailed (exit 1) for a source without a lap."""
    if not req.sources:
        raise InputError("give at least one drive log or GNSS recording", "SOURCE")
    spec = parse_reference(req.reference)
    probes = [probe(p) for p in req.sources]
    ref_probe = probe(spec.path) if spec.path is not None else None
    course = _course(req, probes + ([ref_probe] if ref_probe else []), tracks, calibrations)
    runs = [split_laps(read_run(p, course.track, req.topics), course) for p in probes]
    other = split_laps(read_run(ref_probe, course.track, req.topics), course) if ref_probe is not None else None
    ref = reference_of(spec, runs, course, other)
    warnings = [r.trace.warning for r in runs if r.trace.warning]
    return Analysis(course, runs, ref, table_keys(runs, course, ref), warnings)


__all__ = ["Analysis", "LapsRequest", "ReferenceSpec", "analyse", "parse_sectors"]
