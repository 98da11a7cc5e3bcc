"""``av4ev laps``: lap and sector times of drive logs and GNSS recordings, against the plan and each other."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import FORCE, JSON, PLOT, check_plot, positive
from av4ev_cli.files import check_output

SOURCES = typer.Argument(..., help="drive logs (.mcap) and GNSS recordings (NMEA capture, gpsd JSON capture, MCAP "
                         "of NavSatFix/LocationFix, a ROS 2 recording: rosbag2 folder, .db3 or .mcap).")


LEGEND = ("* a best sector; interp.: a line crossed over a gap, timed by interpolation; delta: against the "
          "reference; off line: distance from the race line; least margin: inside the nearer edge (negative: "
          "outside), @ metres along the race line")


def laps(
    sources: list[Path] = SOURCES,
    track: str = typer.Option(None, "--track", help="Track name or file (default: the drive log's)."),
    raceline: Path = typer.Option(None, "--raceline", metavar="CSV", dir_okay=False,
                                  help="Race line with speeds (default: the track's, else optimised as drive does)."),
    reference: str = typer.Option("best", "--reference", metavar="best|plan|LOG[:LAP]",
                                  help="What the delta is against: the fastest lap, the plan, or a lap of a log."),
    sectors: str = typer.Option("track", "--sectors", metavar="N|track",
                                help="N equal sectors, or the track's sectors: block (default; else thirds)."),
    vehicle: str = typer.Option(None, "--vehicle", help="Vehicle for an optimised race line (default: the log's)."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS", help="The plan's speed cap (default: the "
                                    "log's, else the vehicle's)."),
    plot: Path = PLOT,
    csv: Path = typer.Option(None, "--csv", metavar="FILE.csv", dir_okay=False,
                             help="Every lap resampled every metre along the race line."),
    topic: list[str] = typer.Option(None, "--topic", metavar="[gnss=]/NAME",
                                    help="The fix topic of a recording (default /navsatfix, /gnss/fix, or the "
                                    "only NavSatFix/LocationFix topic)."),
    force: bool = FORCE,
    json_out: bool = JSON,
) -> None:
    """Lap and sector times of drive logs and GNSS recordings, against the plan and each other.

    Examples:
      av4ev laps run.mcap
      av4ev laps run1.mcap run2.mcap --reference plan --plot laps.png
      av4ev laps lap.nmea --track purdue-gp --reference run.mcap:2 --csv laps.csv
      av4ev laps rosbag2_2024_06_01-14_00_00 --track purdue-gp
    """
    from av4ev_cli.analysis.analyse import LapsRequest, analyse, parse_sectors

    env = get_env()
    if max_speed is not None:
        positive(max_speed, "--max-speed")
    from av4ev_cli.log.recording import parse_topics

    topics = parse_topics(list(topic or ()), "gnss", ("gnss",))
    req = LapsRequest(list(sources), track, raceline, reference, parse_sectors(sectors), vehicle, max_speed, topics)
    inputs = [*sources, raceline]
    if reference not in ("best", "plan"):  # a LOG or LOG:LAP is an input too
        inputs += [Path(reference), Path(reference.rpartition(":")[0] or reference)]
    if plot is not None:
        check_plot(plot, inputs=inputs, force=force)
    if csv is not None:
        check_output(csv, inputs=inputs, force=force, where="--csv")
        if plot is not None and Path(csv).resolve() == Path(plot).resolve():
            from av4ev_cli.errors import InputError

            raise InputError("--csv and --plot name the same file", "--csv")
    with env.status(f"analysing {len(sources)} run(s)..."):
        result = analyse(req, env.search("tracks"), env.search("calibrations"))
    _outputs(env, result, plot, csv)
    for warning in result.warnings:
        env.warn(warning)
    if json_out:
        env.print_json(result.keys)
    else:
        _print(env, result.keys, result.reference.label)


def _outputs(env: Environment, result: Any, plot: Path | None, csv: Path | None) -> None:
    if csv is not None:
        from av4ev_cli.analysis.outputs import write_csv

        write_csv(csv, result.runs, result.reference, result.course.distance.length_m)
        result.keys["csv"] = str(csv)
    if plot is not None:
        from av4ev_cli.analysis.plot import plot_laps

        plot_laps(plot, result)
        result.keys["plot"] = str(plot)


def _sector_cell(value: float, best: bool) -> str:
    return f"[bold green]{value:.2f}*[/bold green]" if best else f"{value:.2f}"


def _run_tables(run: dict[str, Any], n_sectors: int) -> tuple[Any, Any]:
    """(the times: lap, delta, gap to the plan, sectors; the driving: speeds, race line, edges, events)."""
    from rich.table import Table

    times = Table("lap", "time s", "delta s", "vs plan s", *(f"S{j + 1} s" for j in range(n_sectors)),
                  title=f"{run['source']} ({run['kind']})", title_justify="left")
    driving = Table("lap", "top/min m/s", "off line RMS/max m", "least margin m @ m", "off-track", "stops",
                    title_justify="left")
    for lap in run["laps"]:
        sectors = [_sector_cell(v, b) for v, b in zip(lap["sector_times_s"], lap["best_sectors"], strict=True)]
        sectors += ["-"] * (n_sectors - len(sectors))
        name = str(lap["lap"]) + (" best" if lap["lap"] == run["best_lap"] else "")
        mark = " interp." if lap["interpolated"] else ""
        times.add_row(name, f"{lap['lap_time_s']:.3f}{mark}", f"{lap['delta_s']:+.3f}", f"{lap['gap_to_plan_s']:+.3f}",
                      *sectors)
        driving.add_row(name, f"{_num(lap['top_speed_mps'])}/{_num(lap['min_speed_mps'])}",
                        f"{_num(lap['rms_offset_m'])}/{_num(lap['max_offset_m'])}",
                        f"{_num(lap['least_margin_m'])} @ {_num(lap['least_margin_at_m'], 0)}",
                        str(lap["off_track_events"]), str(lap["watchdog_stops"]))
    return times, driving


def _num(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _print(env: Environment, keys: dict[str, Any], reference: str) -> None:
    from av4ev_cli.analysis.report import comparison_lines

    n = keys["n_sectors"]
    for run in keys["runs"]:
        for table in _run_tables(run, n):
            env.console.print(table)
        theo = run["theoretical_best_s"]
        partial = ", ".join(f"{p['kind']}-lap {p['to_s'] - p['from_s']:.1f} s" for p in run["partial_laps"]) or "none"
        env.console.print(f"best lap {run['best_lap']}: {run['best_lap_time_s']:.3f} s; theoretical best "
                          f"{_num(theo, 3)} s (best sectors "
                          + " + ".join(f"{v:.2f}" for v in run["best_sector_times_s"]) + f"); untimed: {partial}")
    env.console.print(LEGEND)
    env.console.print(f"race line's predicted lap {keys['raceline_lap_time_s']:.3f} s on {keys['track']}; "
                      f"delta against {reference}")
    if keys["comparison"] is not None:
        for line in comparison_lines(keys["comparison"]):
            env.console.print(line)
