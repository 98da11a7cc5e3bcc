"""``av4ev track``: list, show, check and import track files."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import (
    FORCE,
    JSON,
    PLOT,
    Projection,
    as_flags,
    check_output,
    check_plot,
    parse_origin_opt,
)
from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.resources import open_track

if TYPE_CHECKING:
    from av4ev_cli.track import Track

app = typer.Typer(help="List, show, check and import track files.", no_args_is_help=True)

MIN_SECTOR_M = 10.0  # a shorter sector is over in about 2 s at 5 m/s: a few GNSS fixes
TRACK_ARG = typer.Argument(..., help="Track name (e.g. purdue-gp), YAML file or TUM CSV.")


def track_summary(track: Track) -> dict[str, Any]:
    """The summary ``track show --json`` and ``track import --json`` print (units in key names).

    ``track`` is the track's name, as in ``optimize-raceline``'s JSON.
    """
    seg = track.segment_lengths_m
    measured = [k for k, v in (("left", track.left_m), ("right", track.right_m)) if v is not None]
    return {
        "track": track.name,
        "length_m": round(track.length_m, 3),
        "n_points": track.n_points,
        "closed": track.closed,
        "spacing_mean_m": round(float(seg.mean()), 3),
        "spacing_min_m": round(float(seg.min()), 3),
        "spacing_max_m": round(float(seg.max()), 3),
        "min_width_m": round(float(track.width_m.min()), 3),
        "max_width_m": round(float(track.width_m.max()), 3),
        "has_origin": track.origin is not None,
        "origin": track.origin.as_mapping() if track.origin is not None else None,
        "projection": track.projection,
        "has_boundaries": bool(measured),
        "measured_boundaries": measured,
        "has_raceline": track.raceline is not None,
        "sectors_m": None if track.sectors_m is None else [round(s, 3) for s in track.sectors_m],
        "source": track.source,
        "license": track.license,
        "path": str(track.path) if track.path else None,
    }


def csv_warnings(t: Track) -> list[str]:
    """A TUM CSV read as a loop that looks like an open stretch (its closing gap is long)."""
    if t.path is None or t.path.suffix.lower() not in (".csv", ".txt") or not t.closed:
        return []
    from av4ev_cli.track_import import closing_gap_warning

    w = closing_gap_warning(t.xy_m, t.path.name)
    return [w + " with track import --tum FILE --open"] if w else []


def sectors_text(t: Track) -> str:
    """The sector lines in words: the file's, or drive's thirds."""
    if t.sectors_m is None:
        return f"thirds of the lap (no sectors: block): lines at {t.length_m / 3:.1f}, {2 * t.length_m / 3:.1f} m"
    return (f"{len(t.sectors_m) + 1} from the file: lines at " + ", ".join(f"{s:.1f}" for s in t.sectors_m)
            + " m along the centre line")


def short_sector(t: Track) -> str | None:
    """Why the file's sector lines cannot be timed apart (a sector under MIN_SECTOR_M), None when they can."""
    if t.sectors_m is None:
        return None
    ends = [0.0, *t.sectors_m, t.length_m]
    lengths = [b - a for a, b in zip(ends, ends[1:], strict=False)]
    shortest = min(range(len(lengths)), key=lengths.__getitem__)
    if lengths[shortest] >= MIN_SECTOR_M:
        return None
    return (f"sector {shortest + 1} is {lengths[shortest]:.1f} m long (from {ends[shortest]:.1f} to "
            f"{ends[shortest + 1]:.1f} m along the centre line): sectors must be at least {MIN_SECTOR_M:g} m "
            "apart to be timed apart; move or drop a line in the sectors: block")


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
    from rich.table import Table

    table = Table("name", "where", "path", title="tracks")
    for lbl, n, p, sh in rows:
        table.add_row(n + (" (hidden by an earlier one)" if sh else ""), lbl, str(p))
    env.console.print(table)


@app.command("show")
def show(
    track: str = TRACK_ARG,
    plot: Path = PLOT,
    force: bool = FORCE,
    json_out: bool = JSON,
) -> None:
    """Summarise a track: length, points, spacing, widths, origin, source.

    Example: av4ev track show purdue-gp --plot purdue.png
    """
    env = get_env()
    t = open_track(track, env.search("tracks"))
    if plot is not None:
        check_plot(plot, inputs=[t.path], force=force)
    summary = track_summary(t)
    summary["warnings"] = csv_warnings(t)
    for w in summary["warnings"]:
        env.warn(w)
    if plot is not None:
        from av4ev_cli.plotting import plot_track

        plot_track(t, plot)
        summary["plot"] = str(plot)
    if json_out:
        env.print_json(summary)
        return
    from rich.table import Table

    table = Table(show_header=False, title=f"track {t.name}")
    o = summary["origin"]
    measured = summary["measured_boundaries"]
    for key, value in (
        ("length", f"{summary['length_m']:.1f} m"),
        ("points", f"{summary['n_points']} (spacing {summary['spacing_min_m']:.2f}-{summary['spacing_max_m']:.2f} m, "
                   f"mean {summary['spacing_mean_m']:.2f} m)"),
        ("width", f"{summary['min_width_m']:.2f}-{summary['max_width_m']:.2f} m (left + right)"),
        ("closed", "yes" if t.closed else "no"),
        ("origin", f"{o['lat']:.9f}, {o['lon']:.9f}, " + (f"{o['alt']:.2f} m above the WGS84 ellipsoid"
                   if o["alt"] is not None else "altitude unknown") + f" ({t.projection})" if o else "none (no GNSS use)"),
        ("boundaries", ("measured " + " and ".join(measured) + ("" if len(measured) == 2 else ", the other from widths"))
         if measured else "from widths"),
        ("race line", f"{len(t.raceline)} points" if t.raceline is not None else "none"),
        ("sectors", sectors_text(t)),
        ("source", t.source or "-"),
        ("licence", t.license or "-"),
        ("file", summary["path"] or "-"),
    ):
        table.add_row(key, value)
    env.console.print(table)
    if plot is not None:
        env.info(f"plot written to {plot}")


@app.command("check")
def check(
    track: str = TRACK_ARG,
    vehicle: str = typer.Option("av4ev-gokart", "--vehicle", help="Vehicle file name or path (its width)."),
    margin: float = typer.Option(0.3, "--margin", metavar="M", help="Clearance to each edge, metres."),
    json_out: bool = JSON,
) -> None:
    """Run the geometry checks optimize-raceline runs before it solves; exit 1 with the reason if one fails.

    Checks: enough points, no big gaps or kinks, no self-crossing (also after smoothing),
    room for the vehicle plus the margin everywhere, and sector lines (a sectors: block) far enough apart.

    Example: av4ev track check tracks/new.yaml
    """
    from av4ev_cli.polyline import EdgeDistance
    from av4ev_cli.raceline.preprocess import alpha_bounds, crosses_itself, default_step_m, prepare, tighten_bounds
    from av4ev_cli.resources import open_vehicle

    env = get_env()
    t = open_track(track, env.search("tracks"))
    veh = open_vehicle(vehicle, env.search("calibrations"))
    if not (margin == margin and 0 <= margin < float("inf")):
        raise InputError(f"must be a finite number >= 0, got {margin}", "--margin")
    where = str(t.path) if t.path else t.name
    reason = None
    try:
        ref = prepare(t, min(default_step_m(t.length_m), t.length_m / 20))
        half = veh.width_m / 2
        lo, hi = alpha_bounds(ref, half, margin, where)
        left, right = t.edges()
        frac = ref.s_m / ref.length_m if crosses_itself(ref.xy_m, ref.closed) else None
        tighten_bounds(ref, lo, hi, EdgeDistance(left, t.closed), EdgeDistance(right, t.closed), half + margin,
                       where, frac=frac)
    except InputError as exc:
        reason = exc.detail
    reason = reason or short_sector(t)
    summary = {"track": t.name, "path": where, "ok": reason is None, "reason": reason,
               "sectors_m": None if t.sectors_m is None else [round(s, 3) for s in t.sectors_m]}
    if json_out:
        env.print_json(summary)
    if reason is not None:
        raise WorkFailed(f"{where}: {reason}")
    if not json_out:
        sectors = "" if t.sectors_m is None else f", {len(t.sectors_m) + 1} sectors from the file"
        env.info(f"{where}: ok ({t.n_points} points, {t.length_m:.1f} m, room for {veh.name} "
                 f"with {margin:g} m margin{sectors})")


@app.command("import")
def import_track(
    output: Path = typer.Option(..., "-o", "--output", help="Track YAML to write (a missing tracks/ folder is made).",
                                dir_okay=False),
    tum: Path = typer.Option(None, "--tum", help="TUM racetrack-database CSV (x_m,y_m,w_tr_right_m,w_tr_left_m)."),
    left: Path = typer.Option(None, "--left", help="Survey of the kart's left edge (lat/lon or x,y CSV)."),
    right: Path = typer.Option(None, "--right", help="Survey of the kart's right edge (lat/lon or x,y CSV)."),
    waypoints: Path = typer.Option(None, "--waypoints", help="AV4EV waypoint CSV x,y[,v] (no header)."),
    half_width: float = typer.Option(None, "--half-width", help="Half width in metres, for --waypoints."),
    origin: str = typer.Option(None, "--origin", metavar="LAT,LON[,ALT]", help="WGS84 origin of the local frame."),
    projection: Projection = typer.Option(Projection.enu, "--projection", help="How lat/lon map to local metres."),
    crs: str = typer.Option(None, "--crs", metavar="EPSG:N",
                            help="The surveys' x/y (Easting/Northing) are projected coordinates in this CRS "
                                 "(e.g. EPSG:32616, UTM 16N); read through pyproj."),
    spacing: float = typer.Option(1.0, "--spacing", help="Centre-line spacing in metres, for --left/--right."),
    open_: bool = typer.Option(False, "--open", help="The track is an open stretch, not a loop (--tum)."),
    reverse: bool = typer.Option(False, "--reverse", help="Flip the driving direction."),
    start: str = typer.Option(None, "--start", metavar="X,Y", help="Put the start/finish at the centre-line point nearest X,Y (m)."),
    name: str = typer.Option(None, "--name", help="Track name (default: the file name)."),
    source: str = typer.Option(None, "--source", help="Where the data came from (stored in the file)."),
    license_: str = typer.Option(None, "--license", help="Licence of the data (stored in the file)."),
    force: bool = FORCE,
    json_out: bool = JSON,
) -> None:
    """Import a track from a TUM CSV, two boundary surveys, or an AV4EV waypoint CSV.

    Examples:
      av4ev track import --tum Monza.csv -o tracks/monza.yaml
      av4ev track import --left outer.csv --right inner.csv --origin 40.4377,-86.9444 -o tracks/x.yaml
      av4ev track import --waypoints waypoints.csv --half-width 1.8 -o tracks/y.yaml
    """
    from dataclasses import replace

    from av4ev_cli.geo import parse_xy
    from av4ev_cli.track_import import IMPORT_STAGES, OPEN_HINT, import_boundaries, import_tum, import_waypoints
    from av4ev_cli.track_io import save_track

    env = get_env()
    chosen = [n for n, v in (("--tum", tum), ("--left/--right", left or right), ("--waypoints", waypoints)) if v]
    if len(chosen) != 1:
        raise InputError("give exactly one source: --tum FILE, --left FILE --right FILE, or --waypoints FILE "
                         f"(got {', '.join(chosen) or 'none'})", "track import")
    if crs is not None and not (left or right):
        raise InputError("--crs applies to boundary surveys (--left/--right)", "--crs")
    org = parse_origin_opt(origin)
    start_xy = parse_xy(start, "--start") if start else None
    proj = projection.value
    check_output(output, "-o", inputs=[tum, left, right, waypoints], force=force,
                 make_folder=output.parent.name == "tracks")
    warnings: list[str] = []
    flags = {"half_width_m": "--half-width", "spacing_m": "--spacing", "crs": "--crs", "start_xy": "--start"}
    with as_flags(flags):
        if tum:
            t, warnings = import_tum(tum, name, closed=not open_)
            warnings = [w + " (--open)" if w.endswith(OPEN_HINT) else w for w in warnings]
            if org is not None:
                t = replace(t, origin=org, projection=proj)
        elif waypoints:
            if half_width is None:
                raise InputError("--waypoints needs --half-width M (metres from the path to each edge)", "track import")
            t, warnings = import_waypoints(waypoints, half_width, name, org)
            t = replace(t, projection=proj)
        else:
            if not (left and right):
                raise InputError("boundary import needs both --left FILE and --right FILE", "track import")
            with env.progress("finding the centre line between the two edges", total=IMPORT_STAGES) as bar:
                t, warnings = import_boundaries(left, right, org, proj, spacing, name, crs=crs,
                                                on_stage=bar.advance)
        if reverse:
            t = t.reversed()
        if start_xy is not None:
            t = t.with_start_near(*start_xy)
    t = replace(t, name=name or output.stem, source=source or t.source, license=license_ or t.license, path=output)
    save_track(t, output)
    for w in warnings:
        env.warn(w)
    summary = track_summary(t)
    summary["output"] = str(output)
    summary["warnings"] = warnings
    if json_out:
        env.print_json(summary)
    else:
        env.info(f"wrote {output}: {t.n_points} points, {t.length_m:.1f} m, "
                 f"width {summary['min_width_m']:.2f}-{summary['max_width_m']:.2f} m, "
                 f"{'closed' if t.closed else 'open'}")
