"""``av4ev record-waypoints``: record a track from a GNSS receiver (or a replay of one)."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.literal import cell, markup, shown
from av4ev_cli.cli.ntrip_options import GGA_INTERVAL, NTRIP, NTRIP_VERSION, corrections_config, rtcm_port_option
from av4ev_cli.cli.options import JSON, as_flags, parse_origin_opt, positive
from av4ev_cli.errors import ExitStatus, InputError, WorkFailed
from av4ev_cli.files import OutputExists
from av4ev_cli.geo import PROJECTIONS
from av4ev_cli.gnss import sources
from av4ev_cli.gnss.settings import MinFix, RecorderSettings, What, default
from av4ev_cli.gnss.sources.gpsd import GPSD_DEFAULT
from av4ev_cli.resources import open_track, open_vehicle

if TYPE_CHECKING:
    from av4ev_cli.gnss.corrections import Corrections, CorrectionsConfig
    from av4ev_cli.gnss.recorder import Recorder

SPEED_MARGIN = 1.5  # jump gate: vehicle top speed x this
DEFAULT_TOP_SPEED_MPS = 5.0  # when no vehicle file can be found
PLAIN_EVERY_S = 5.0
# ``--gpsd [HOST:PORT]`` and ``--sim [TRACK]``: the CLI turns ``--gpsd X`` into ``--gpsd-server X``.
OPTIONAL_VALUES = {"--gpsd": "--gpsd-server", "--sim": "--sim-track"}
# the core's parameter names -> the flags the user typed (``--gpsd X`` arrives as --gpsd-server X)
FLAGS = {"port": "--port", "baud": "--baud", "server": "--gpsd", "bag": "--bag", "topic": "--topic",
         "min_fix": "--min-fix", "spacing_m": "--spacing", "period_s": "--period", "what": "--what",
         "half_width_m": "--half-width", "origin": "--origin", "projection": "--projection",
         "auto_close": "--auto-close", "min_length_m": "--min-length", "close_radius_m": "--close-radius",
         "max_speed_mps": "--max-speed", "min_speed_mps": "--min-speed"}


def _d(name: str) -> str:
    """`` (default X)`` for a help text, from RecorderSettings (the only place defaults live)."""
    v = default(name)
    return f" (default {v.value if isinstance(v, Enum) else f'{v:g}'})"


def record_waypoints(
    port: str = typer.Option(None, "--port", metavar="DEVICE", help="Serial device of an NMEA receiver, e.g. /dev/ttyUSB0."),
    baud: int = typer.Option(115200, "--baud", help="Serial baud rate, with --port."),
    nmea_file: Path = typer.Option(None, "--nmea-file", metavar="FILE", help="Replay a captured NMEA stream."),
    gpsd_flag: bool = typer.Option(False, "--gpsd", help="Read fixes from gpsd (see --gpsd-server)."),
    gpsd_server: str = typer.Option(None, "--gpsd-server", metavar="HOST:PORT",
                                    help=f"gpsd address, implies --gpsd (default {GPSD_DEFAULT})."),
    bag: Path = typer.Option(None, "--bag", metavar="BAG", help="A recording: a rosbag2 folder (metadata.yaml + .db3 or .mcap), a .db3, or an MCAP file (ROS 2 bag, av4ev drive log, Foxglove MCAP) with NavSatFix or LocationFix."),
    topic: list[str] = typer.Option(None, "--topic", metavar="[ROLE=]/NAME", help="A topic of --bag: gnss=/name (or /name alone) for the fixes (default /navsatfix, /gnss/fix, or the only one), heading=/name for AttEuler headings (default /atteuler). Repeatable."),
    sim: bool = typer.Option(False, "--sim", help="Simulated RTK receiver driving one lap (see --sim-track)."),
    sim_track: str = typer.Option(None, "--sim-track", metavar="TRACK",
                                  help="Track the simulator drives, implies --sim (default purdue-gp)."),
    recover: Path = typer.Option(None, "--recover", metavar="JOURNAL", help="Build the track from a journal left by a killed run."),
    output: Path = typer.Option(..., "-o", "--output", help="Track YAML to write, e.g. tracks/NAME.yaml.", dir_okay=False),
    min_fix: MinFix = typer.Option(None, "--min-fix", case_sensitive=False, help="Worst fix accepted" + _d("min_fix") + "."),
    spacing: float = typer.Option(None, "--spacing", metavar="M", help="Metres between points" + _d("spacing_m") + "."),
    period: float = typer.Option(None, "--period", metavar="S", help="Seconds between points, instead of --spacing."),
    what: What = typer.Option(None, "--what", case_sensitive=False, help="What is driven: the centre line or an edge" + _d("what") + "."),
    half_width: float = typer.Option(None, "--half-width", metavar="M", help="Half track width stored with the centre line" + _d("half_width_m") + "."),
    origin: str = typer.Option(None, "--origin", metavar="LAT,LON[,ALT]", help="Origin of the local frame (default the first accepted fix)."),
    projection: str = typer.Option(None, "--projection", metavar="|".join(PROJECTIONS), help=f"{' or '.join(PROJECTIONS)} (default {default('projection')})."),
    auto_close: bool = typer.Option(None, "--auto-close/--no-auto-close", help="Stop and close the loop when back at the start."),
    min_length: float = typer.Option(None, "--min-length", metavar="M", help="Path length before the loop may close" + _d("min_length_m") + "."),
    close_radius: float = typer.Option(None, "--close-radius", metavar="M", help="How near the start closes the loop" + _d("close_radius_m") + "."),
    vehicle: str = typer.Option(None, "--vehicle", help="Vehicle file whose top speed bounds jumps (default av4ev-gokart)."),
    max_speed: float = typer.Option(None, "--max-speed", metavar="MPS", help=f"Reject jumps faster than this (default vehicle top speed x {SPEED_MARGIN:g})."),
    min_speed: float = typer.Option(None, "--min-speed", metavar="MPS", help="No points while slower than this (standing still)" + _d("min_speed_mps") + "."),
    realtime: bool = typer.Option(False, "--realtime", help="Replay --nmea-file, --bag and --sim at receiver speed, not as fast as possible."),
    max_duration: float = typer.Option(None, "--max-duration", metavar="S", help="Stop after this many seconds of wall time."),
    force: bool = typer.Option(False, "--force", help="Replace an existing track (and its .fixes.csv)."),
    ntrip_url: str = NTRIP,
    ntrip_version: int = NTRIP_VERSION,
    rtcm_port: str = rtcm_port_option("--port"),
    gga_interval: float = GGA_INTERVAL,
    json_out: bool = JSON,
) -> int:
    """Record a track (centre line or an edge) from GNSS while the kart goes round.

    Examples:
      av4ev record-waypoints --port /dev/ttyUSB0 --auto-close -o tracks/purdue.yaml
      av4ev record-waypoints --port /dev/ttyACM0 --ntrip ntrip://me@caster.example.org:2101/VRS -o tracks/purdue.yaml
      av4ev record-waypoints --nmea-file capture.nmea --min-fix gps -o tracks/test.yaml
      av4ev record-waypoints --bag rosbag2_2024_06_01-14_00_00 --min-fix rtk-fixed -o tracks/purdue.yaml
      av4ev record-waypoints --recover tracks/purdue.yaml.journal -o tracks/purdue.yaml
    """
    from av4ev_cli.gnss import session  # the recorder and its numpy/scipy only when recording

    env = get_env()
    gpsd_at = gpsd_server if gpsd_server is not None else GPSD_DEFAULT if gpsd_flag else None
    sim_name = sim_track if sim_track is not None else "purdue-gp" if sim else None
    src = _SourceArgs(port, baud, nmea_file, gpsd_at, bag, list(topic or ()), sim_name, recover, realtime)
    with as_flags(FLAGS):
        src.check()
        ntrip_args = corrections_config(ntrip_url, ntrip_version, rtcm_port, gga_interval, receiver_port=src.port,
                                        gpsd=src.gpsd, baud=src.baud, receiver_flag="--port",
                                        command="record-waypoints")
        if spacing is not None and period is not None:
            raise InputError("give --spacing or --period, not both", "record-waypoints")
        if max_duration is not None:
            positive(max_duration, "--max-duration")
        with _output_hints():
            session.check_outputs(output, src.inputs, force, recovering=recover)
        given = {k: v for k, v in (
            ("min_fix", min_fix), ("what", what), ("half_width_m", half_width), ("projection", projection),
            ("auto_close", auto_close), ("min_length_m", min_length), ("close_radius_m", close_radius),
            ("max_speed_mps", max_speed), ("min_speed_mps", min_speed), ("origin", parse_origin_opt(origin)))
            if v is not None}
        if spacing is not None or period is not None:
            given.update(spacing_m=spacing, period_s=period)
        if max_speed is None and vehicle is not None:
            given["max_speed_mps"] = open_vehicle(vehicle, env.search("calibrations")).max_speed_mps * SPEED_MARGIN
        if recover is not None:
            RecorderSettings().updated(**given)  # the values given are checked before the journal is read
            return _recovered(env, session.recover(recover, output, given), json_out)
        if "max_speed_mps" not in given:  # --max-speed or --vehicle given: the kart file is not needed
            given["max_speed_mps"] = _default_max_speed(env)
        settings = RecorderSettings().updated(**given)
        if ntrip_args is None:
            return _record(env, src.open(env), settings, output, max_duration, json_out)
        return _record_with_ntrip(env, src, ntrip_args, settings, output, max_duration, json_out)


@dataclass(frozen=True)
class _SourceArgs:
    """The source options as given: exactly one source must be set."""

    port: str | None
    baud: int
    nmea_file: Path | None
    gpsd: str | None  # HOST:PORT
    bag: Path | None
    topic: list[str]
    sim_track: str | None
    recover: Path | None
    realtime: bool

    @property
    def inputs(self) -> list[Path]:
        return [p for p in (self.nmea_file, self.bag, self.recover) if p is not None]

    def check(self) -> None:
        chosen = [n for n, v in (("--port", self.port), ("--nmea-file", self.nmea_file), ("--gpsd", self.gpsd),
                                 ("--bag", self.bag), ("--sim", self.sim_track), ("--recover", self.recover))
                  if v is not None]
        if len(chosen) != 1:
            raise InputError("give exactly one source: --port, --nmea-file, --gpsd, --bag, --sim or --recover "
                             f"(got {', '.join(chosen) or 'none'})", "record-waypoints")
        if self.topic and self.bag is None:
            raise InputError("--topic goes with --bag", "record-waypoints")

    def open(self, env: Environment, corrections: Corrections | None = None) -> sources.Source:
        """The source; a live receiver (``--port``, ``--gpsd``) through the device layer's GNSS link, feeding
        ``corrections`` (its fixes, and the receiver's port for the RTCM)."""
        if self.port is not None or self.gpsd is not None:
            from av4ev_cli.links.gnss_link import GnssLink

            return GnssLink(self.port, self.baud, self.gpsd, corrections=corrections,
                            read_timeout_s=sources.TICK_S).as_source()
        if self.nmea_file is not None:
            return sources.nmea_file(self.nmea_file, realtime=self.realtime)
        if self.bag is not None:
            from av4ev_cli.log.recording import parse_topics

            roles = parse_topics(self.topic, "gnss", sources.bag_roles)
            return sources.bag(self.bag, realtime=self.realtime, topics=roles)
        name = self.sim_track or "purdue-gp"
        return sources.simulator(open_track(name, env.search("tracks")), realtime=self.realtime, name=name)


def _record_with_ntrip(env: Environment, src: _SourceArgs, cfg: CorrectionsConfig, settings: RecorderSettings,
                       output: Path, max_duration: float | None, json_out: bool) -> int:
    """Record while a caster's corrections go to the receiver (its --port, or --rtcm-port)."""
    from av4ev_cli.cli import ntrip_options
    from av4ev_cli.gnss.corrections import Corrections

    corr = Corrections(cfg)
    source = src.open(env, corr)
    try:
        ntrip_options.start(corr)
    except BaseException:
        source.close()
        raise

    def items() -> Iterator[Any]:
        try:
            for item in source:
                for ev in corr.events():  # "ntrip", so they do not count as the receiver's reconnects
                    yield sources.SourceEvent("ntrip", ev.message)
                yield item
        finally:
            source.close()

    label = f"{source.label}, corrections from {corr.label}"
    try:
        return _record(env, sources.Source(label, items(), source.parser, source.counts), settings, output,
                       max_duration, json_out, corr)
    finally:
        corr.stop()


def _record(env: Environment, source: sources.Source, settings: RecorderSettings, output: Path,
            max_duration: float | None, json_out: bool, corr: Corrections | None = None) -> int:
    """Run a live recording to ``output`` and report it (with the NTRIP counters when ``corr`` is given)."""
    from av4ev_cli.gnss import session
    from av4ev_cli.gnss.recorder import Journal, Recorder

    with _output_hints():
        journal = Journal(session.journal_for(output), {"output": str(output), "source": source.label,
                                                        "settings": settings.to_dict(), "started_unix_s": time.time()})
    rec = Recorder(settings, journal)
    live = _Live(env, None if corr is None else corr.rows)
    try:
        end = session.run(source, rec, live.update, live.event, max_duration)
    except BaseException:
        if not rec.fixes:  # a journal without fixes would only block the next run
            journal.close(remove=True)
        raise
    finally:
        live.stop()
    stats = source.parser.stats if source.parser is not None else None
    summary = session.write_outputs(rec, output, source.label, journal, end,
                                    no_data_reason=stats.no_valid_nmea() if stats is not None else None)
    summary["stream"] = stats.as_dict() if stats is not None else None  # NMEA sources only
    counts = source.counts  # gpsd: what it skipped or passed on; a bag: its topics and headings
    if counts is not None:
        import dataclasses

        summary["bag" if isinstance(counts, sources.BagCounts) else "gpsd"] = dataclasses.asdict(counts)
    if corr is not None:
        summary["ntrip"] = corr.report()
    return _report(env, summary, json_out, end.exit_code)


def _recovered(env: Environment, summary: dict[str, Any], json_out: bool) -> int:
    damaged = summary["journal_lines_bad"] - summary["journal_last_line_torn"]
    if summary["journal_last_line_torn"]:
        env.warn("the journal's last line was cut short and skipped (normal after kill -9)")
    if damaged:
        env.warn(f"{damaged} unreadable line(s) before the end of the journal skipped: the journal is "
                 "damaged, and the fixes on those lines are lost")
    return _report(env, summary, json_out, 0)


@contextlib.contextmanager
def _output_hints() -> Iterator[None]:
    """Add the command line that helps to the core's output refusals."""
    from av4ev_cli.cli.options import output_exists
    from av4ev_cli.gnss.recorder import JournalExists

    try:
        yield
    except OutputExists as exc:
        raise output_exists(exc) from None
    except JournalExists as exc:
        raise InputError(f"a journal from an earlier run is here: build its track with --recover {exc.path} "
                         "-o TRACK.yaml, or delete it", str(exc.path)) from None


def _default_max_speed(env: Environment) -> float:
    try:
        return open_vehicle("av4ev-gokart", env.search("calibrations")).max_speed_mps * SPEED_MARGIN
    except InputError:
        return DEFAULT_TOP_SPEED_MPS * SPEED_MARGIN


def _report(env: Environment, summary: dict[str, Any], json_out: bool, code: int) -> int:
    rej = ", ".join(f"{k} {v}" for k, v in summary["rejected"].items() if v) or "none"
    if summary["output"]:
        env.info(shown(f"{summary['ended']}: wrote {summary['output']}: {summary['n_points']} points, "
                       f"{summary['length_m']:.1f} m, {'closed' if summary['closed'] else 'open'}; "
                       f"{summary['accepted_fixes']} fixes accepted (raw in {summary['fixes_csv']}), rejected: {rej}"))
    else:
        env.info(shown(f"{summary['ended']}: {summary['accepted_fixes']} fixes accepted, rejected: {rej}"
                       + (f"; raw fixes in {summary['fixes_csv']}" if summary["fixes_csv"] else "")))
    if json_out:
        env.print_json(summary)
    if code == ExitStatus.FAILED:
        raise WorkFailed(summary["ended"] + (f"; no track written: {summary['no_track_reason']}"
                                             if not summary["output"] else f"; wrote {summary['output']} from "
                                             "the fixes so far"))
    if code:
        return code
    if not summary["output"]:
        reason = f"no track written: {summary['no_track_reason']}"
        if summary.get("stream") and str(summary["no_track_reason"]).startswith("no valid NMEA"):
            raise InputError(reason)  # the input is not NMEA at all: bad input, exit 2
        raise WorkFailed(reason)
    return ExitStatus.OK


class _Live:
    """Live status on stderr: a rich Live panel on a terminal, a plain line every few seconds otherwise."""

    def __init__(self, env: Environment, extra: Callable[[], list[tuple[str, str]]] | None = None) -> None:
        self.env = env
        self.extra = extra
        self._live = None
        self._last_draw = 0.0
        self._last_plain = time.monotonic()
        if env.is_terminal:
            from rich.live import Live

            self._live = Live(console=env.console, refresh_per_second=4, transient=False)
            self._live.start()

    def event(self, ev: sources.SourceEvent) -> None:
        style = "yellow" if ev.kind == "disconnected" else "green" if ev.kind == "reconnected" else "cyan"
        text = f"[{style}]{markup(ev.kind)}:[/{style}] {markup(ev.message)}"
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
            rows = status_fields(rec) + (self.extra() if self.extra is not None else [])
            self.env.info(shown(" | ".join(f"{k} {v}" for k, v in rows)))

    def _table(self, rec: Recorder) -> Any:
        from rich.table import Table

        t = Table(show_header=False, title="record-waypoints", box=None)
        for k, v in status_fields(rec) + (self.extra() if self.extra is not None else []):
            t.add_row(cell(k), cell(v))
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
        acc = f"σ {f.sigma_m:.3f} m" + (" (estimate)" if f.sigma_is_estimate else "")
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

