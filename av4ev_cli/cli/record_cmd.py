"""``av4ev record-waypoints``: record a track from a GNSS receiver (or a replay of one)."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import typer
from rich.markup import escape

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import JSON, one_of, parse_origin_opt, positive
from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.files import OutputExists
from av4ev_cli.geo import PROJECTIONS
from av4ev_cli.gnss import session, sources
from av4ev_cli.gnss.nmea import NmeaStreamParser
from av4ev_cli.gnss.recorder import WHATS, Journal, Recorder, RecorderSettings
from av4ev_cli.resources import open_track, open_vehicle

MIN_FIX_CHOICES = ("rtk-fixed", "rtk-float", "dgps", "gps")
SPEED_MARGIN = 1.5  # jump gate: vehicle top speed x this
DEFAULT_TOP_SPEED_MPS = 5.0  # when no vehicle file can be found
PLAIN_EVERY_S = 5.0
# ``--gpsd [HOST:PORT]`` and ``--sim [TRACK]``: the CLI turns ``--gpsd X`` into ``--gpsd-server X``.
OPTIONAL_VALUES = {"--gpsd": "--gpsd-server", "--sim": "--sim-track"}


def record_waypoints(
    port: str = typer.Option(None, "--port", metavar="DEVICE", help="Serial device of an NMEA receiver, e.g. /dev/ttyUSB0."),
    baud: int = typer.Option(115200, "--baud", help="Serial baud rate, with --port."),
    nmea_file: Path = typer.Option(None, "--nmea-file", metavar="FILE", help="Replay a captured NMEA stream."),
    gpsd_flag: bool = typer.Option(False, "--gpsd", help="Read fixes from gpsd (see --gpsd-server)."),
    gpsd_server: str = typer.Option(None, "--gpsd-server", metavar="HOST:PORT",
                                    help=f"gpsd address, implies --gpsd (default {sources.GPSD_DEFAULT})."),
    bag: Path = typer.Option(None, "--bag", metavar="FILE.mcap", help="ROS 2 / Foxglove MCAP with NavSatFix or LocationFix."),
    topic: str = typer.Option(None, "--topic", help="Topic in --bag (needed when it has several GNSS topics)."),
    sim: bool = typer.Option(False, "--sim", help="Simulated RTK receiver driving one lap (see --sim-track)."),
    sim_track: str = typer.Option(None, "--sim-track", metavar="TRACK",
                                  help="Track the simulator drives, implies --sim (default purdue-gp)."),
    recover: Path = typer.Option(None, "--recover", metavar="JOURNAL", help="Build the track from a journal left by a killed run."),
    output: Path = typer.Option(..., "-o", "--output", help="Track YAML to write, e.g. tracks/NAME.yaml.", dir_okay=False),
    min_fix: str = typer.Option(None, "--min-fix", help="Worst fix accepted: rtk-fixed, rtk-float, dgps or gps (default rtk-float)."),
    spacing: float = typer.Option(None, "--spacing", metavar="M", help="Metres between points (default 0.5)."),
    period: float = typer.Option(None, "--period", metavar="S", help="Seconds between points, instead of --spacing."),
    what: str = typer.Option(None, "--what", help="What is driven: centerline, left or right (edge) (default centerline)."),
    half_width: float = typer.Option(None, "--half-width", metavar="M", help="Half track width stored with the centre line (default 1.8)."),
    origin: str = typer.Option(None, "--origin", metavar="LAT,LON[,ALT]", help="Origin of the local frame (default the first accepted fix)."),
    projection: str = typer.Option(None, "--projection", help="enu or equirectangular (default enu)."),
    auto_close: bool = typer.Option(None, "--auto-close/--no-auto-close", help="Stop and close the loop when back at the start."),
    min_length: float = typer.Option(None, "--min-length", metavar="M", help="Path length before the loop may close (default 50)."),
    close_radius: float = typer.Option(None, "--close-radius", metavar="M", help="How near the start closes the loop (default 3)."),
    vehicle: str = typer.Option(None, "--vehicle", help="Vehicle file whose top speed bounds jumps (default av4ev-gokart)."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS", help="Reject jumps faster than this (default vehicle top speed x 1.5)."),
    min_speed: float = typer.Option(None, "--min-speed", metavar="MPS", help="No points while slower than this (standing still) (default 0.3)."),
    realtime: bool = typer.Option(False, "--realtime", help="Replay --nmea-file, --bag and --sim at receiver speed, not as fast as possible."),
    max_duration: float = typer.Option(None, "--max-duration", metavar="S", help="Stop after this many seconds of wall time."),
    force: bool = typer.Option(False, "--force", help="Replace an existing track (and its .fixes.csv)."),
    json_out: bool = JSON,
) -> int:
    """Record a track (centre line or an edge) from GNSS while the kart goes round.

    Examples:
      av4ev record-waypoints --port /dev/ttyUSB0 --auto-close -o tracks/purdue.yaml
      av4ev record-waypoints --nmea-file capture.nmea --min-fix gps -o tracks/test.yaml
      av4ev record-waypoints --recover tracks/purdue.yaml.journal -o tracks/purdue.yaml
    """
    env = get_env()
    gpsd_on = gpsd_flag or gpsd_server is not None
    sim_on = sim or sim_track is not None
    chosen = [n for n, on in (("--port", port is not None), ("--nmea-file", nmea_file is not None), ("--gpsd", gpsd_on),
                              ("--bag", bag is not None), ("--sim", sim_on), ("--recover", recover is not None)) if on]
    if len(chosen) != 1:
        raise InputError("give exactly one source: --port, --nmea-file, --gpsd, --bag, --sim or --recover "
                         f"(got {', '.join(chosen) or 'none'})", "record-waypoints")
    if topic is not None and bag is None:
        raise InputError("--topic goes with --bag", "record-waypoints")
    inputs = [p for p in (nmea_file, bag, recover) if p is not None]
    try:
        session.check_outputs(output, inputs, force, recovering=recover)
    except OutputExists as exc:
        raise InputError("exists; refusing to replace it (give --force to replace it)", str(exc.path)) from None
    if spacing is not None and period is not None:
        raise InputError("give --spacing or --period, not both", "record-waypoints")
    if max_duration is not None:
        positive(max_duration, "--max-duration")
    overrides = _overrides(min_fix, spacing, period, what, half_width, origin, projection, auto_close, min_length,
                           close_radius, max_speed, min_speed, vehicle, env)
    if recover is not None:
        summary = session.recover(recover, output, overrides)
        if summary["journal_lines_bad"]:
            env.warn(f"{summary['journal_lines_bad']} unreadable journal line(s) skipped "
                     "(a torn last line after kill -9 is normal)")
        return _report(env, summary, json_out, 0)

    if "max_speed_mps" not in overrides:  # --max-speed or --vehicle given: the kart file is not needed
        overrides["max_speed_mps"] = _default_max_speed(env)
    settings = replace(RecorderSettings(), **overrides)
    parser = NmeaStreamParser()
    label, items = _open_source(env, parser, port, baud, nmea_file, gpsd_on, gpsd_server, bag, topic, sim_on,
                                sim_track, realtime)
    journal = Journal(session.journal_for(output), {"output": str(output), "source": label, "settings": settings.to_dict(),
                                     "started_unix_s": time.time()})
    rec = Recorder(settings, journal)
    live = _Live(env)
    try:
        end = session.run(items, rec, live.update, live.event, max_duration)
    finally:
        live.stop()
    summary = session.write_outputs(rec, output, label, journal, end)
    summary["stream"] = None if bag is not None or gpsd_on else parser.stats.as_dict()  # NMEA sources only
    return _report(env, summary, json_out, end.exit_code)


def _overrides(min_fix: str | None, spacing: float | None, period: float | None, what: str | None,
               half_width: float | None, origin: str | None, projection: str | None, auto_close: bool | None,
               min_length: float | None, close_radius: float | None, max_speed: float | None,
               min_speed: float | None, vehicle: str | None, env: Environment) -> dict[str, Any]:
    """The settings given on the command line (validated), by RecorderSettings field."""
    o: dict[str, Any] = {}
    if min_fix is not None:
        o["min_fix"] = one_of(min_fix.strip().lower(), MIN_FIX_CHOICES, "--min-fix")
    if spacing is not None:
        o["spacing_m"], o["period_s"] = positive(spacing, "--spacing"), None
    if period is not None:
        o["period_s"], o["spacing_m"] = positive(period, "--period"), None
    if what is not None:
        o["what"] = one_of(what, WHATS, "--what")
    if half_width is not None:
        o["half_width_m"] = positive(half_width, "--half-width")
    org = parse_origin_opt(origin)
    if org is not None:
        o["origin"] = (org.lat_deg, org.lon_deg, org.alt_m)
    if projection is not None:
        o["projection"] = one_of(projection, PROJECTIONS, "--projection")
    if auto_close is not None:
        o["auto_close"] = auto_close
    if min_length is not None:
        o["min_length_m"] = positive(min_length, "--min-length")
    if close_radius is not None:
        o["close_radius_m"] = positive(close_radius, "--close-radius")
    if max_speed is not None:
        o["max_speed_mps"] = positive(max_speed, "--max-speed")
    elif vehicle is not None:
        o["max_speed_mps"] = open_vehicle(vehicle, env.search("calibrations")).max_speed_mps * SPEED_MARGIN
    if min_speed is not None:
        if not (min_speed >= 0 and min_speed != float("inf")):
            raise InputError(f"must be a finite number >= 0, got {min_speed}", "--min-speed")
        o["min_speed_mps"] = min_speed
    return o


def _default_max_speed(env: Environment) -> float:
    try:
        return open_vehicle("av4ev-gokart", env.search("calibrations")).max_speed_mps * SPEED_MARGIN
    except InputError:
        return DEFAULT_TOP_SPEED_MPS * SPEED_MARGIN


def _open_source(env: Environment, parser: NmeaStreamParser, port: str | None, baud: int, nmea_file: Path | None,
                 gpsd_on: bool, gpsd_server: str | None, bag: Path | None, topic: str | None, sim_on: bool,
                 sim_track: str | None, realtime: bool) -> tuple[str, Any]:
    if port is not None:
        if baud <= 0:
            raise InputError(f"must be > 0, got {baud}", "--baud")
        return f"serial {port} @ {baud} baud", sources.serial_port(port, baud, parser)
    if nmea_file is not None:
        return f"nmea-file {nmea_file}", sources.nmea_file(nmea_file, parser, realtime)
    if gpsd_on:
        server = gpsd_server or sources.GPSD_DEFAULT
        host, p = sources.parse_host_port(server)
        return f"gpsd {host}:{p}", sources.gpsd(server)
    if bag is not None:
        items = sources.bag(bag, topic, realtime)
        return f"bag {bag}" + (f" topic {topic}" if topic else ""), items
    name = sim_track or "purdue-gp"
    track = open_track(name, env.search("tracks"))
    return f"sim {name}", sources.simulator(track, parser, realtime)


def _report(env: Environment, summary: dict[str, Any], json_out: bool, code: int) -> int:
    rej = ", ".join(f"{k} {v}" for k, v in summary["rejected"].items() if v) or "none"
    if summary["output"]:
        env.info(f"{summary['ended']}: wrote {summary['output']}: {summary['n_points']} points, "
                 f"{summary['length_m']:.1f} m, {'closed' if summary['closed'] else 'open'}; "
                 f"{summary['accepted_fixes']} fixes accepted (raw in {summary['fixes_csv']}), rejected: {rej}")
    else:
        env.info(f"{summary['ended']}: {summary['accepted_fixes']} fixes accepted, rejected: {rej}"
                 + (f"; raw fixes in {summary['fixes_csv']}" if summary["fixes_csv"] else ""))
    if json_out:
        env.print_json(summary)
    if code == 1:
        raise WorkFailed(summary["ended"] + (f"; no track written: {summary['no_track_reason']}"
                                             if not summary["output"] else f"; wrote {summary['output']} from "
                                             "the fixes so far"))
    if code:
        return code
    if not summary["output"]:
        raise WorkFailed(f"no track written: {summary['no_track_reason']}")
    return 0


class _Live:
    """Live status on stderr: a rich Live panel on a terminal, a plain line every few seconds otherwise."""

    def __init__(self, env: Environment) -> None:
        self.env = env
        self._live = None
        self._last_draw = 0.0
        self._last_plain = time.monotonic()
        if env.is_terminal:
            from rich.live import Live

            self._live = Live(console=env.console, refresh_per_second=4, transient=False)
            self._live.start()

    def event(self, ev: sources.SourceEvent) -> None:
        style = "yellow" if ev.kind == "disconnected" else "green" if ev.kind == "reconnected" else "cyan"
        text = f"[{style}]{escape(ev.kind)}:[/{style}] {escape(ev.message)}"
        if self._live is not None:
            self._live.console.print(text)
        else:
            self.env.console.print(text, markup=True, highlight=False)

    def update(self, rec: Recorder) -> None:
        now = time.monotonic()
        if self._live is not None:
            if now - self._last_draw >= 0.2:
                self._last_draw = now
                self._live.update(self._table(rec))
        elif now - self._last_plain >= PLAIN_EVERY_S:
            self._last_plain = now
            self.env.info(status_line(rec))

    def _table(self, rec: Recorder) -> Any:
        from rich.table import Table

        t = Table(show_header=False, title="record-waypoints", box=None)
        for k, v in status_fields(rec):
            t.add_row(k, v)
        return t

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def status_fields(rec: Recorder) -> list[tuple[str, str]]:
    """(label, value) rows of the live view."""
    f = rec.stats.last
    q = f.quality.label if f is not None else "waiting"
    acc = "-"
    if f is not None and f.sigma_m is not None:
        acc = f"σ {f.sigma_m:.3f} m"
    elif f is not None and f.hdop is not None:
        acc = f"HDOP {f.hdop:.1f}"
    sp = rec.stats.speed_mps
    rej = ", ".join(f"{k} {v}" for k, v in sorted(rec.stats.rejected.items()) if v) or "none"
    return [("fix", q + ("" if f is None or f.quality >= rec.min_quality else f" (below {rec.s.min_fix})")),
            ("satellites", str(f.sats) if f is not None and f.sats is not None else "-"), ("accuracy", acc),
            ("points", str(len(rec.points))), ("distance", f"{rec.length_m:.1f} m"),
            ("speed", f"{sp:.1f} m/s" if sp is not None else "-"),
            ("accepted", str(rec.stats.accepted)), ("rejected", rej)]


def status_line(rec: Recorder) -> str:
    """The plain one-line status for non-terminals."""
    return " | ".join(f"{k} {v}" for k, v in status_fields(rec))

