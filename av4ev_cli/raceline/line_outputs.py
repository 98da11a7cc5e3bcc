"""The files ``optimize-raceline`` writes from a result: the race line CSV, the track YAML with the line
stored in it, and the plot, all rendered in memory first and then written together (all or none)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from av4ev_cli.raceline import RacelineResult


def line_csv_text(res: RacelineResult, fmt: str) -> str:
    """The race line as CSV: ``fmt`` "tum" (the TUM trajectory format) or "av4ev" (x,y,v)."""
    from av4ev_cli.raceline.export import av4ev_csv_text, tum_csv_text, tum_table

    ln = res.line
    if fmt == "tum":
        return tum_csv_text(tum_table(ln.s_m, ln.xy_m, ln.yaw_rad, ln.kappa_radpm, ln.v_mps, ln.ax_mps2,
                                      ln.length_m, res.ref.closed))
    return av4ev_csv_text(ln.xy_m, ln.v_mps, res.ref.closed)


def write_line_outputs(res: RacelineResult, output: Path | None, fmt: str, track_file: Path | None,
                       track_path: Path | None, plot: Path | None) -> dict[str, str]:
    """Write the asked-for files together; returns what was written under the summary's keys
    (``output``, ``track_file``, ``plot``, in that order). ``track_file`` gets the YAML of
    ``track_path`` with the line (x, y, v) stored in it, nothing else changed."""
    from av4ev_cli.files import write_together
    from av4ev_cli.track_io import updated_track_text

    files: list[tuple[Path, bytes]] = []
    written: dict[str, str] = {}
    if output is not None:
        files.append((output, line_csv_text(res, fmt).encode()))
        written["output"] = str(output)
    if track_file is not None and track_path is not None:
        files.append((track_file, updated_track_text(track_path, res.xyv()).encode()))
        written["track_file"] = str(track_file)
    if plot is not None:
        from av4ev_cli.plotting import figure_bytes
        from av4ev_cli.raceline.line_plot import raceline_figure

        files.append((plot, figure_bytes(raceline_figure(res), plot)))
        written["plot"] = str(plot)
    write_together(files)
    return written
