"""``av4ev raceline``: race-line tools; ``compare`` judges lines from any tool on one track."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, PLOT, as_flags, check_plot, positive
from av4ev_cli.errors import WorkFailed
from av4ev_cli.resources import open_track, open_vehicle

DEFAULT_VEHICLE = "av4ev-gokart"
app = typer.Typer(help="Race-line tools: compare lines from any tool on a track.", no_args_is_help=True)


@app.command("compare")
def compare(
    track: str = typer.Argument(..., help="Track name (e.g. purdue-gp), track YAML, or TUM racetrack-database CSV."),
    lines: list[Path] = typer.Argument(..., help="Line CSVs: TUM trajectory (optimize-raceline -o), TUM race line "
                                       "(# x_m,y_m) or x,y,v rows.", dir_okay=False),
    vehicle: str = typer.Option(DEFAULT_VEHICLE, "--vehicle", help="Vehicle file name or path (width, limits)."),
    step: float = typer.Option(None, "--step", metavar="M",
                               help="Resampling step in metres (default from the length, as optimize-raceline)."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS",
                                    help="Speed cap in m/s (default: the vehicle's max_speed_mps)."),
    plot: Path = PLOT,
    force: bool = typer.Option(False, "--force", help="Replace an existing --plot file."),
    json_out: bool = JSON,
) -> None:
    """Lap time, sectors, curvature and margins of race lines from any tool; exit 1 if one leaves the track.

    Examples:
      av4ev raceline compare purdue-gp ours.csv theirs.csv --plot compare.png
      av4ev raceline compare Monza.csv Monza_raceline.csv --vehicle race-car --json
    """
    from av4ev_cli.raceline.compare import compare_lines, plot_comparison, read_line

    env = get_env()
    if step is not None:
        positive(step, "--step")
    if max_speed is not None:
        positive(max_speed, "--max-speed")
    t = open_track(track, env.search("tracks"))
    if plot is not None:
        check_plot(plot, inputs=[t.path, *lines], force=force)
    veh = open_vehicle(vehicle, env.search("calibrations"))
    named = [(str(p), read_line(p)) for p in lines]
    with env.status(f"comparing {len(named)} line(s) on {t.name}..."), \
            as_flags({"step_m": "--step", "max_speed_mps": "--max-speed"}):
        cmp = compare_lines(t, named, veh, max_speed, step)
    summary = cmp.summary()
    if plot is not None:
        plot_comparison(cmp, plot)
        summary["plot"] = str(plot)
    if json_out:
        env.print_json(summary)
    else:
        table = Table("line", "lap s", "sectors s", "length m", "int k^2", "max |k|", "margin L m @s", "margin R m @s",
                      title=f"{t.name} under {veh.name}")
        for rep in [cmp.centerline, *cmp.lines]:
            d = rep.as_dict()
            table.add_row(Path(d["name"]).name, f"{d['lap_time_s']:.3f}",
                          " ".join(f"{x:.2f}" for x in d["sector_times_s"]), f"{d['length_m']:.1f}",
                          f"{d['kappa_sq_integral']:.4f}", f"{d['max_abs_kappa']:.4f}",
                          f"{d['min_margin_left_m']:.2f} @{d['min_margin_left_at']['centerline_s_m']:.0f}",
                          f"{d['min_margin_right_m']:.2f} @{d['min_margin_right_at']['centerline_s_m']:.0f}")
        env.console.print(table)
        if plot is not None:
            env.info(f"wrote {plot}")
    off = [(rep, rep.outside_at) for rep in cmp.lines if rep.outside_at is not None]
    if off:
        rep, where = off[0]
        more = f" ({len(off) - 1} more line(s) leave it too)" if len(off) > 1 else ""
        raise WorkFailed(f"{rep.name} leaves the track at {where.text()}, "
                         f"{rep.n_outside} point(s) outside{more}")
