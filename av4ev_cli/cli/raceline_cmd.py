"""``av4ev optimize-raceline``: minimum-curvature race line, speed profile and lap time."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.table import Table

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import FORCE, JSON, PLOT, as_flags, check_output, check_plot, distinct_outputs
from av4ev_cli.cli.track_cmd import csv_warnings
from av4ev_cli.errors import InputError
from av4ev_cli.files import same_file
from av4ev_cli.resources import is_shipped_file, open_track, open_vehicle

if TYPE_CHECKING:
    from av4ev_cli.track import Track

DEFAULT_VEHICLE = "av4ev-gokart"


class Method(StrEnum):
    """``--method``: the names of av4ev_cli.raceline.METHODS (a test keeps them equal)."""

    fastest = "fastest"
    mincurv = "mincurv"
    mincurv_iter = "mincurv-iter"
    shortest = "shortest"


class Format(StrEnum):
    """``--format``: the names of av4ev_cli.raceline.export.FORMATS (a test keeps them equal)."""

    tum = "tum"
    av4ev = "av4ev"


# the core names its parameters; the user typed these flags
FLAGS = {"step_m": "--step", "method": "--method", "margin_m": "--margin", "max_speed_mps": "--max-speed"}


def optimize_raceline(
    track: str = typer.Argument(..., help="Track name (e.g. purdue-gp), track YAML, or TUM racetrack-database CSV."),
    vehicle: str = typer.Option(DEFAULT_VEHICLE, "--vehicle", help="Vehicle file name or path (width, limits)."),
    step: float = typer.Option(None, "--step", metavar="M",
                               help="Node spacing in metres (default from the track length: ~1 m kart, 3 m F1)."),
    method: Method = typer.Option(Method.fastest, "--method", help="fastest (least lap time: a search between "
                                  "curvature and length, never slower than the others), shortest, mincurv (Heilmeier, "
                                  "one linearisation) or mincurv-iter (re-linearised until the true curvature stops "
                                  "improving)."),
    margin: float = typer.Option(0.3, "--margin", metavar="M",
                                 help="Clearance between the vehicle's side and the track edge, metres."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS",
                                    help="Speed cap in m/s (default, and at most: the vehicle's max_speed_mps)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="Race line CSV to write (TUM trajectory format unless --format av4ev)."),
    fmt: Format = typer.Option(Format.tum, "--format", help="tum (s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; "
                               "ax_mps2) or av4ev (x,y,v)."),
    write_track: bool = typer.Option(False, "--write-track",
                                     help="Also store the race line (x, y, v) in the track YAML, changing nothing "
                                          "else; a shipped track is copied to ./tracks/NAME.yaml instead."),
    plot: Path = PLOT,
    force: bool = FORCE,
    json_out: bool = JSON,
) -> None:
    """Optimise a race line (the fastest lap by default) and its speed profile; report the lap time.

    Examples:
      av4ev optimize-raceline purdue-gp -o raceline.csv --plot raceline.png
      av4ev optimize-raceline Monza.csv --vehicle race-car --step 3 --json
    """
    from av4ev_cli.raceline import optimize
    from av4ev_cli.raceline.line_outputs import write_line_outputs

    env = get_env()
    t = open_track(track, env.search("tracks"))
    veh_path = env.search("calibrations").resolve(vehicle, "vehicle file")
    veh = open_vehicle(veh_path, env.search("calibrations"))
    inputs = [t.path, veh_path]
    track_file = _track_file_to_write(t, inputs, force) if write_track else None
    if output is not None:
        check_output(output, "-o", inputs=inputs, force=force)
    if plot is not None:
        check_plot(plot, inputs=inputs, force=force)
    distinct_outputs([("-o", output), ("--plot", plot), ("--write-track", track_file)])
    warnings = csv_warnings(t)
    if max_speed is not None and max_speed == max_speed and max_speed > veh.max_speed_mps:
        warnings.append(f"--max-speed {max_speed:g} is above {veh.name}'s max_speed_mps; "
                        f"the cap is {veh.max_speed_mps:g} m/s")
    for w in warnings:
        env.warn(w)
    with as_flags(FLAGS), env.status(f"optimising the race line of {t.name} ({method.value})..."):
        res = optimize(t, veh, step, method.value, margin, max_speed)
    summary = res.summary()
    if max_speed is not None:
        summary["max_speed_asked_mps"] = max_speed
    summary["warnings"] = warnings
    summary.update(write_line_outputs(res, output, fmt.value, track_file, t.path, plot))
    if json_out:
        env.print_json(summary)
        return
    _print_summary(summary, f"race line {t.name} ({method.value}, {veh.name})", margin)


def _track_file_to_write(t: Track, inputs: list, force: bool) -> Path:
    """Where --write-track stores the line: the track YAML itself, or for a shipped track a copy in
    ./tracks/ (said on the terminal); checked as an output."""
    env = get_env()
    if t.path is None or t.path.suffix.lower() not in (".yaml", ".yml"):
        raise InputError("--write-track needs a track YAML (name or path), not a CSV", "--write-track")
    from av4ev_cli.track_io import check_updatable

    check_updatable(t.path)
    if not is_shipped_file(t.path):
        return check_output(t.path, "--write-track", update=True)
    track_file = (env.cwd or Path.cwd()) / "tracks" / f"{t.path.stem}.yaml"  # a shipped track is never written
    if same_file(track_file, t.path):  # the source checkout's own tracks/
        raise InputError(f"{t.path} is a shipped track and is never written; copy it and pass the copy, "
                         "or run from a folder whose ./tracks/ should get the updated copy", "--write-track")
    check_output(track_file, "--write-track", inputs=inputs, force=force, make_folder=True)
    env.info(f"{t.path.stem} is a shipped track, which is never written: the race line goes to a copy, "
             f"{track_file}")
    return track_file


def _print_summary(summary: dict, title: str, margin: float) -> None:
    """The summary as a table on the terminal, and what was written."""
    env = get_env()
    table = Table(show_header=False, title=title)
    for key, value in (
        ("lap time", f"{summary['lap_time_s']:.3f} s (centre line {summary['centerline_lap_time_s']:.3f} s)"),
        ("length", f"{summary['length_m']:.1f} m (centre line {summary['centerline_length_m']:.1f} m)"),
        ("points", f"{summary['n_points']} at {summary['step_m']:.2f} m"),
        ("max |kappa|", f"{summary['max_abs_kappa']:.4f} 1/m"),
        ("int kappa^2 ds", f"{summary['kappa_sq_integral']:.4f} 1/m (centre line "
                           f"{summary['centerline_kappa_sq_integral']:.4f})"),
        ("min margin", f"{summary['min_margin_m']:.3f} m to the edge beside the vehicle (asked {margin:g} m)"),
        ("speed", f"{summary['v_min_mps']:.2f}-{summary['v_max_reached_mps']:.2f} m/s "
                  f"(cap {summary['max_speed_mps']:g} m/s)"),
        ("iterations", f"{summary['iterations']} QP(s): {summary['ipm_iterations']} interior-point iterations, "
                       f"OSQP confirmed {summary['osqp_checked']} ({summary['osqp_iterations']} iterations)"
                       + (f", {summary['osqp_unconfirmed']} not confirmed" if summary.get("osqp_unconfirmed") else "")),
        ("solve time", f"{summary['solve_time_s']:.3f} s"),
    ):
        table.add_row(key, value)
    if "selected" in summary:
        tried = ", ".join(f"{c['method']} {c['lap_time_s']:.3f} s" for c in summary.get("candidates", []))
        table.add_row("selected", f"{summary['selected']} (tried: {tried})")
    env.console.print(table)
    for key in ("output", "track_file", "plot"):
        if key in summary:
            env.info(f"wrote {summary[key]}")
