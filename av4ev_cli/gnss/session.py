"""One recording run: drive a source through the recorder, then write the track, the raw CSV and a summary.

The CLI picks the source and renders; everything that decides what ends up on disk is here.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from av4ev_cli.errors import EXIT_SIGINT, EXIT_SIGTERM, Terminated, WorkFailed
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.recorder import CLOSE_QUIET_S, REASONS, Journal, Recorder, RecorderSettings, beside, read_journal, write_fixes_csv
from av4ev_cli.gnss.sources import Item, SourceEvent
from av4ev_cli.track import save_track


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
    Ctrl-C or SIGTERM. The journal is synced on every item and tick; the source is closed."""
    ended, code, reconnects = "source ended", 0, 0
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
        ended, code = "interrupted (Ctrl-C)", EXIT_SIGINT
    except Terminated:
        ended, code = "terminated (SIGTERM)", EXIT_SIGTERM
    rec.finish()
    return RunEnd(ended, code, reconnects, time.monotonic() - t0)


def fixes_csv_path(output: Path) -> Path:
    """``tracks/x.yaml`` -> ``tracks/x.fixes.csv``."""
    return output.with_suffix(".fixes.csv")


def write_outputs(rec: Recorder, output: Path, label: str, journal: Journal | None, end: RunEnd) -> dict[str, Any]:
    """Write the track (if the points make one) and the raw CSV atomically, then remove the journal.

    Returns the summary (the ``--json`` object). A write error is WorkFailed and keeps the journal.
    """
    csv_path = fixes_csv_path(output)
    reason = rec.no_track_reason()
    target = output if reason is None else csv_path
    try:
        if reason is None:
            save_track(rec.build_track(output.stem, f"recorded by av4ev record-waypoints from {label}, "
                                                    f"min fix {rec.s.min_fix}, {rec.s.what}", output), output)
        if rec.fixes:
            target = csv_path
            write_fixes_csv(csv_path, rec.fixes)
    except OSError as exc:  # disk full, read-only: the journal stays for --recover
        kept = f"; the fixes are kept in {journal.path}" if journal is not None else ""
        raise WorkFailed(f"cannot write {target}: {exc.strerror or exc}{kept}") from None
    if journal is not None:
        journal.close(remove=True)  # everything is in the track file and the CSV now
    written = reason is None
    ts = [f.time_s for f in rec.fixes if f.time_s is not None]
    return {
        "output": str(output) if written else None, "n_points": len(rec.points) if written else 0,
        "length_m": round(rec.loop_length_m, 3) if written else 0.0, "closed": rec.closed and written,
        "accepted_fixes": rec.stats.accepted, "rejected": {r: rec.stats.rejected.get(r, 0) for r in REASONS},
        "stationary_fixes": rec.stats.stationary, "source": label,
        "duration_s": round(ts[-1] - ts[0], 3) if len(ts) > 1 else 0.0, "wall_time_s": round(end.wall_s, 3),
        "fixes_csv": str(csv_path) if rec.fixes else None, "what": rec.s.what, "min_fix": rec.s.min_fix,
        "origin": None if rec.origin is None else {"lat": rec.origin.lat_deg, "lon": rec.origin.lon_deg,
                                                   "alt": rec.origin.alt_m},
        "ended": end.ended, "no_track_reason": reason, "reconnects": end.reconnects,
    }


def recover(journal_path: Path, output: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """Rebuild the track of a killed run from its journal (settings from its header, ``overrides`` on top).

    The journal is removed when the track was written and it is the one beside ``output``.
    """
    header, fixes, bad = read_journal(journal_path)
    raw = header.get("settings") if isinstance(header.get("settings"), dict) else {}
    settings = replace(RecorderSettings.from_dict(raw, f"--recover {journal_path}"), **overrides)
    rec = Recorder(settings)
    for f in fixes:
        rec.offer(f)
    rec.finish()
    label = f"recover {journal_path} (from {header.get('source', '?')})"
    summary = write_outputs(rec, output, label, None, RunEnd("recovered", 0, 0, 0.0))
    removed = summary["output"] is not None and journal_path.resolve() == beside(output, ".journal").resolve()
    if removed:
        journal_path.unlink(missing_ok=True)
    return {**summary, "journal_lines_bad": bad, "journal_removed": removed, "stream": None}
