"""``av4ev optimize-raceline``: minimum-curvature race line, speed profile and lap time."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, PLOT, one_of, positive, writable
from av4ev_cli.errors import InputError
from av4ev_cli.resources import open_track, open_vehicle

DEFAULT_VEHICLE = "av4ev-gokart"


def optimize_raceline(
    track: str = typer.Argument(..., help="Track name (e.g. purdue-gp), track YAML, or TUM racetrack-database CSV."),
    vehicle: str = typer.Option(DEFAULT_VEHICLE, "--vehicle", help="Vehicle file name or path (width, limits)."),
    step: float = typer.Option(None, "--step", metavar="M",
                               help="Node spacing in metres (default from the track length: ~1 m kart, 3 m F1)."),
    method: str = typer.Option("fastest", "--method", help="fastest (least lap time: a search between curvature "
                               "and length), shortest, mincurv (Heilmeier, one linearisation) or "
                               "mincurv-iter (re-linearised until the true curvature stops improving)."),
    margin: float = typer.Option(0.3, "--margin", metavar="M",
                                 help="Clearance between the vehicle's side and the track edge, metres."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS",
                                    help="Speed cap in m/s (default: the vehicle's max_speed_mps)."),
    output: Path = typer.Option(None, "-o", "--output", dir_okay=False,
                                help="Race line CSV to write (TUM trajectory format unless --format av4ev)."),
    fmt: str = typer.Option("tum", "--format", help="tum (s_m; x_m; y_m; psi_rad; kappa_radpm; vx_mps; ax_mps2) "
                            "or av4ev (x,y,v)."),
    write_track: bool = typer.Option(False, "--write-track",
                                     help="Also store the race line (x, y, v) in the track YAML, keeping the rest."),
    plot: Path = PLOT,
    json_out: bool = JSON,
) -> None:
    """Optimise a minimum-curvature race line and its speed profile; report the lap time.

    Examples:
      av4ev optimize-raceline purdue-gp -o raceline.csv --plot raceline.png
      av4ev optimize-raceline Monza.csv --vehicle race-car --step 3 --json
    """
    from av4ev_cli.raceline import METHODS, optimize
    from av4ev_cli.raceline.export import FORMATS, tum_table, write_av4ev_csv, write_tum_csv

    env = get_env()
    one_of(method, METHODS, "--method")
    one_of(fmt, FORMATS, "--format")
    if step is not None:
        positive(step, "--step")
    if max_speed is not None:
        positive(max_speed, "--max-speed")
    if not (margin == margin and 0 <= margin < float("inf")):
        raise InputError(f"must be a finite number >= 0, got {margin}", "--margin")
    if output is not None:
        writable(output, "-o")
    if plot is not None:
        writable(plot, "--plot")
    t = open_track(track, env.search("tracks"))
    if write_track and (t.path is None or t.path.suffix.lower() not in (".yaml", ".yml")):
        raise InputError("--write-track needs a track YAML (name or path), not a CSV", "--write-track")
    veh = open_vehicle(vehicle, env.search("calibrations"))
    with env.status(f"optimising the race line of {t.name} ({method})..."):
        res = optimize(t, veh, step, method, margin, max_speed)
    summary = res.summary()
    ln = res.line
    if output is not None:
        if fmt == "tum":
            write_tum_csv(output, tum_table(ln.s_m, ln.xy_m, ln.yaw_rad, ln.kappa_radpm, ln.v_mps, ln.ax_mps2,
                                            ln.length_m, res.ref.closed))
        else:
            write_av4ev_csv(output, ln.xy_m, ln.v_mps, res.ref.closed)
        summary["output"] = str(output)
    if write_track:
        from av4ev_cli.track import write_raceline

        write_raceline(t.path, res.xyv())
        summary["track_file"] = str(t.path)
    if plot is not None:
        from av4ev_cli.raceline.plot import plot_raceline

        plot_raceline(res, plot)
        summary["plot"] = str(plot)
    if json_out:
        env.print_json(summary)
        return
    table = Table(show_header=False, title=f"race line {t.name} ({method}, {veh.name})")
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
                       f"OSQP confirmed {summary['osqp_checked']} ({summary['osqp_iterations']} iterations)"),
        ("solve time", f"{summary['solve_time_s']:.3f} s"),
    ):
        table.add_row(key, value)
    env.console.print(table)
    for key in ("output", "track_file", "plot"):
        if key in summary:
            env.info(f"wrote {summary[key]}")
