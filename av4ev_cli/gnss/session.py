"""One recording run: drive a source through the recorder, then write the track, the raw CSV and a summary.

The CLI picks the source and renders; everything that decides what ends up on disk is here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import ExitStatus, InputError, Terminated
from av4ev_cli.files import WriteFailed, check_output, same_file, write_together
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.recorder import (
    CLOSE_QUIET_S,
    REASONS,
    Journal,
    JournalFailed,
    Recorder,
    RecorderSettings,
    beside,
    fixes_csv_text,
    journal_exists,
    read_journal,
)
from av4ev_cli.gnss.sources import Item, SourceEvent
from av4ev_cli.track_io import track_to_yaml


@dataclass(frozen=True)
class RunEnd:
    """How a run ended: a phrase for the user, the exit code it implies (0, 130, 143), reconnects seen."""

    ended: str
    exit_code: int
    reconnects: int
    wall_s: float


def run(items: Iterator[Item], rec: Recorder, on_update: Callable[[Recorder], None],
        on_event: Callable[[SourceEvent], None], max_duration_s: float | None = None) -> RunEnd:
    """Feed every item of a source to ``rec`` until the source ends, the loop closes, time runs out,
    Ctrl-C, SIGTERM or the journal cannot be written (exit code 1). The journal is synced on every
    item and tick; the source is closed."""
    ended, code, reconnects = "source ended", ExitStatus.OK, 0
    t0 = last_fix = time.monotonic()
    try:
        try:
            for item in items:
                now = time.monotonic()
                if isinstance(item, Fix):
                    if rec.offer(item) is None:
                        last_fix = now
                else:
                    if isinstance(item, SourceEvent):
                        reconnects += item.kind == "reconnected"
                        on_event(item)
                    rec.tick()
                if rec.closing and now - last_fix >= CLOSE_QUIET_S:
                    rec.source_quiet()
                on_update(rec)
                if rec.done:
                    ended = "loop closed"
                    break
                if max_duration_s is not None and time.monotonic() - t0 >= max_duration_s:
                    ended = "--max-duration reached"
                    break
        finally:
            close = getattr(items, "close", None)
            if close is not None:
                close()
            rec.tick()
    except KeyboardInterrupt:
        ended, code = "interrupted (Ctrl-C)", ExitStatus.SIGINT
    except Terminated:
        ended, code = "terminated (SIGTERM)", ExitStatus.SIGTERM
    except JournalFailed as exc:
        ended, code = f"stopped: {exc}", ExitStatus.FAILED
    rec.finish()
    return RunEnd(ended, code, reconnects, time.monotonic() - t0)


def fixes_csv_path(output: Path) -> Path:
    """``tracks/x.yaml`` -> ``tracks/x.fixes.csv``."""
    return output.with_suffix(".fixes.csv")


def journal_for(output: Path) -> Path:
    """``tracks/x.yaml`` -> ``tracks/x.yaml.journal``."""
    return beside(output, ".journal")


def check_outputs(output: Path, inputs: list[Path], force: bool, recovering: Path | None = None) -> None:
    """Before any work: the track, its ``.fixes.csv`` and its journal may be written.

    None of them may be the same file as an input (``recovering``, the journal being rebuilt, may be
    the journal beside ``output``); an existing track or CSV needs ``force``; a live run refuses to
    start while a journal of an earlier run is beside ``output``. InputError (exit 2) otherwise. A
    missing ``tracks/`` folder is made for an output under it (one level), as ``track import`` does.
    """
    csv_path, j_path = fixes_csv_path(output), journal_for(output)
    for derived in (csv_path, j_path):
        for inp in inputs:
            if derived == j_path and recovering is not None and same_file(inp, recovering):
                continue
            if same_file(derived, inp):
                raise InputError(f"would write {derived}, which is the input {inp}; choose another output",
                                 str(output))
    check_output(output, inputs=inputs, force=force, make_folder=output.parent.name == "tracks")  # as track import
    check_output(csv_path, inputs=inputs, force=force)
    if recovering is None:
        if j_path.exists() or j_path.is_symlink():  # before opening the receiver
            raise journal_exists(j_path)
        check_output(j_path, inputs=inputs)


def write_outputs(rec: Recorder, output: Path, label: str, journal: Journal | None, end: RunEnd,
                  no_data_reason: str | None = None) -> dict[str, Any]:
    """Write the track (if the points make one) and the raw CSV together, then remove the journal.

    A run that makes no track writes the CSV alone, and only where no earlier track or CSV is
    (a failed run leaves an earlier pair as it was; its fixes then stay in the journal). A write
    that fails leaves the earlier files and the journal as they were; the summary says why.
    ``no_data_reason`` explains an empty run better than the recorder can (no valid NMEA).
    Returns the summary (the ``--json`` object).
    """
    csv_path = fixes_csv_path(output)
    reason = rec.no_track_reason()
    if reason is not None and not rec.fixes and no_data_reason is not None:
        reason = no_data_reason
    files: list[tuple[Path, bytes]] = []
    csv_bytes = fixes_csv_text(rec.fixes).encode() if rec.fixes else b""
    if reason is None:
        track = rec.build_track(output.stem, f"recorded by av4ev record-waypoints from {label}, "
                                             f"min fix {rec.s.min_fix}, {rec.s.what}", output)
        files = [(output, track_to_yaml(track).encode()), (csv_path, csv_bytes)]
    elif rec.fixes and not (output.exists() or csv_path.exists()):
        files = [(csv_path, csv_bytes)]
    elif rec.fixes:
        kept = f"; the fixes are kept in {journal.path}" if journal is not None else ""
        reason += f"; the earlier {output} and {csv_path} were left as they were{kept}"
    written = False
    try:
        write_together(files)
        written = True
    except WriteFailed as exc:  # disk full, read-only: the journal stays for --recover
        kept = f"; the fixes are kept in {journal.path}" if journal is not None else ""
        reason = f"{exc}{kept}"
    track_written = written and reason is None
    if journal is not None:
        # everything is in the track file and the CSV now (or there was nothing to keep)
        journal.close(remove=(written and bool(files)) or not rec.fixes)
    ts = [f.time_s for f in rec.fixes if f.time_s is not None]
    return {
        "output": str(output) if track_written else None, "n_points": len(rec.points) if track_written else 0,
        "length_m": round(rec.loop_length_m, 3) if track_written else 0.0, "closed": rec.closed and track_written,
        "accepted_fixes": rec.stats.accepted, "rejected": {r: rec.stats.rejected.get(r, 0) for r in REASONS},
        "stationary_fixes": rec.stats.stationary, "source": label,
        "duration_s": round(ts[-1] - ts[0], 3) if len(ts) > 1 else 0.0, "wall_time_s": round(end.wall_s, 3),
        "fixes_csv": str(csv_path) if written and files else None, "what": rec.s.what, "min_fix": rec.s.min_fix,
        "origin": None if rec.origin is None else {"lat": rec.origin.lat_deg, "lon": rec.origin.lon_deg,
                                                   "alt": rec.origin.alt_m},
        "ended": end.ended, "no_track_reason": reason, "reconnects": end.reconnects,
    }


def recover(journal: Path, output: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """Rebuild the track of a killed run from its journal (settings from its header, ``overrides`` on top).

    The journal is removed when the track was written and it is the one beside ``output``.
    """
    got = read_journal(journal)
    settings = RecorderSettings.from_dict(got.header.get("settings"), str(journal)).updated(**overrides)
    rec = Recorder(settings)
    for f in got.fixes:
        rec.offer(f)
    rec.finish()
    label = f"recover {journal} (from {got.header.get('source', '?')})"
    summary = write_outputs(rec, output, label, None, RunEnd("recovered", 0, 0, 0.0))
    removed = summary["output"] is not None and same_file(journal, journal_for(output))
    if removed:
        journal.unlink(missing_ok=True)
    return {**summary, "journal_lines_bad": got.bad_lines + got.torn_last, "journal_last_line_torn": got.torn_last,
            "journal_removed": removed, "stream": None}
