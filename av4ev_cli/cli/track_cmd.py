"""``av4ev track``: list, show and import track files."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, PLOT, one_of, parse_origin_opt, positive, writable
from av4ev_cli.errors import InputError
from av4ev_cli.geo import PROJECTIONS, parse_xy
from av4ev_cli.resources import open_track
from av4ev_cli.track import as_plain_summary, save_track

app = typer.Typer(help="List, show and import track files.", no_args_is_help=True)


@app.command("list")
def list_tracks(json_out: bool = JSON) -> None:
    """List the tracks found in ./tracks, the user's config folder and the shipped set.

    Example: av4ev track list
    """
    env = get_env()
    rows = env.search("tracks").listing()
    if json_out:
        env.print_json({"tracks": [{"name": n, "where": lbl, "path": str(p), "shadowed": sh} for lbl, n, p, sh in rows]})
        return
    table = Table("name", "where", "path", title="tracks")
    for lbl, n, p, sh in rows:
        table.add_row(n + (" (hidden by an earlier one)" if sh else ""), lbl, str(p))
    env.console.print(table)


@app.command("show")
def show(
    track: str = typer.Argument(..., help="Track name (e.g. purdue-gp), YAML file or TUM CSV."),
    plot: Path = PLOT,
    json_out: bool = JSON,
) -> None:
    """Summarise a track: length, points, spacing, widths, origin, source.

    Example: av4ev track show purdue-gp --plot purdue.png
    """
    env = get_env()
    t = open_track(track, env.search("tracks"))
    summary = as_plain_summary(t)
    if plot is not None:
        from av4ev_cli.plotting import plot_track

        plot_track(t, writable(plot, "--plot"))
        summary["plot"] = str(plot)
    if json_out:
        env.print_json(summary)
        return
    table = Table(show_header=False, title=f"track {t.name}")
    o = summary["origin"]
    for key, value in (
        ("length", f"{summary['length_m']:.1f} m"),
        ("points", f"{summary['n_points']} (spacing {summary['spacing_min_m']:.2f}-{summary['spacing_max_m']:.2f} m, "
                   f"mean {summary['spacing_mean_m']:.2f} m)"),
        ("width", f"{summary['min_width_m']:.2f}-{summary['max_width_m']:.2f} m (left + right)"),
        ("closed", "yes" if t.closed else "no"),
        ("origin", f"{o['lat']:.9f}, {o['lon']:.9f}, {o['alt']:.2f} m ({t.projection})" if o else "none (no GNSS use)"),
        ("boundaries", "measured" if summary["has_boundaries"] else "from widths"),
        ("race line", f"{len(t.raceline)} points" if t.raceline is not None else "none"),
        ("source", t.source or "-"),
        ("licence", t.license or "-"),
        ("file", summary["path"] or "-"),
    ):
        table.add_row(key, value)
    env.console.print(table)
    if plot is not None:
        env.info(f"plot written to {plot}")


@app.command("import")
def import_track(
    output: Path = typer.Option(..., "-o", "--output", help="Track YAML to write.", dir_okay=False),
    tum: Path = typer.Option(None, "--tum", help="TUM racetrack-database CSV (x_m,y_m,w_tr_right_m,w_tr_left_m)."),
    left: Path = typer.Option(None, "--left", help="Survey of the kart's left edge (lat/lon or x,y CSV)."),
    right: Path = typer.Option(None, "--right", help="Survey of the kart's right edge (lat/lon or x,y CSV)."),
    waypoints: Path = typer.Option(None, "--waypoints", help="AV4EV waypoint CSV x,y[,v] (no header)."),
    half_width: float = typer.Option(None, "--half-width", help="Half width in metres, for --waypoints."),
    origin: str = typer.Option(None, "--origin", metavar="LAT,LON[,ALT]", help="WGS84 origin of the local frame."),
    projection: str = typer.Option("enu", "--projection", help="enu (default) or equirectangular."),
    spacing: float = typer.Option(1.0, "--spacing", help="Centre-line spacing in metres, for --left/--right."),
    reverse: bool = typer.Option(False, "--reverse", help="Flip the driving direction."),
    start: str = typer.Option(None, "--start", metavar="X,Y", help="Put the start/finish at the centre-line point nearest X,Y (m)."),
    name: str = typer.Option(None, "--name", help="Track name (default: the file name)."),
    source: str = typer.Option(None, "--source", help="Where the data came from (stored in the file)."),
    license_: str = typer.Option(None, "--license", help="Licence of the data (stored in the file)."),
    json_out: bool = JSON,
) -> None:
    """Import a track from a TUM CSV, two boundary surveys, or an AV4EV waypoint CSV.

    Examples:
      av4ev track import --tum Monza.csv -o tracks/monza.yaml
      av4ev track import --left outer.csv --right inner.csv --origin 40.4377,-86.9444 -o tracks/x.yaml
      av4ev track import --waypoints waypoints.csv --half-width 1.8 -o tracks/y.yaml
    """
    from dataclasses import replace

    from av4ev_cli.track_import import import_boundaries, import_tum_csv, import_waypoints

    env = get_env()
    chosen = [n for n, v in (("--tum", tum), ("--left/--right", left or right), ("--waypoints", waypoints)) if v]
    if len(chosen) != 1:
        raise InputError("give exactly one source: --tum FILE, --left FILE --right FILE, or --waypoints FILE "
                         f"(got {', '.join(chosen) or 'none'})", "track import")
    one_of(projection, PROJECTIONS, "--projection")
    writable(output, "-o")
    org = parse_origin_opt(origin)
    start_xy = parse_xy(start, "--start") if start else None
    warnings: list[str] = []
    if tum:
        t = import_tum_csv(tum, name)
        if org is not None:
            t = replace(t, origin=org, projection=projection)
    elif waypoints:
        if half_width is None:
            raise InputError("--waypoints needs --half-width M (metres from the path to each edge)", "track import")
        t, warnings = import_waypoints(waypoints, positive(half_width, "--half-width"), name, org)
        t = replace(t, projection=projection)
    else:
        if not (left and right):
            raise InputError("boundary import needs both --left FILE and --right FILE", "track import")
        with env.status("finding the centre line between the two edges..."):
            t, warnings = import_boundaries(left, right, org, projection, positive(spacing, "--spacing"), name)
    if reverse:
        t = t.reversed()
    if start_xy is not None:
        t = t.with_start_near(*start_xy)
    t = replace(t, name=name or output.stem, source=source or t.source, license=license_ or t.license, path=output)
    save_track(t, output)
    for w in warnings:
        env.warn(w)
    summary = as_plain_summary(t)
    summary["output"] = str(output)
    summary["warnings"] = warnings
    if json_out:
        env.print_json(summary)
    else:
        env.info(f"wrote {output}: {t.n_points} points, {t.length_m:.1f} m, "
                 f"width {summary['min_width_m']:.2f}-{summary['max_width_m']:.2f} m, "
                 f"{'closed' if t.closed else 'open'}")
