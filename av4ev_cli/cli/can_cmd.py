"""``av4ev can-monitor`` (live table, logs, the pre-run health check) and ``av4ev can-selftest``."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.literal import cell, markup, shown
from av4ev_cli.cli.options import JSON, as_flags, positive
from av4ev_cli.errors import ExitStatus, InputError

BUS_FLAGS = {"interface": "--interface", "channel": "--channel", "bitrate": "--bitrate",
             "sample_point": "--sample-point"}
INTERFACE_HELP = "python-can interface: socketcan, slcan, pcan, kvaser, virtual, ..."
DEFAULT_CHECK_S = 2.0


def can_monitor(
    interface: str = typer.Option(None, "--interface", help=INTERFACE_HELP),
    channel: str = typer.Option(None, "--channel", help="python-can channel: can0, /dev/ttyACM0, PCAN_USBBUS1, a pty ..."),
    bitrate: int = typer.Option(50000, "--bitrate", help="Bus bitrate in bit/s (the kart: 50000)."),
    sample_point: float = typer.Option(None, "--sample-point", metavar="PCT", help="Sample point in % for slcan/pcan (the firmware: 60)."),
    replay: Path = typer.Option(None, "--replay", metavar="FILE", help="Read a recorded log: .asc .blf .log .trc .csv .mcap."),
    realtime: bool = typer.Option(False, "--realtime", help="Replay at the recorded pace, not as fast as possible."),
    dbc: Path = typer.Option(None, "--dbc", metavar="FILE", help="Another team's DBC instead of the shipped av4ev.dbc."),
    log: Path = typer.Option(None, "--log", metavar="FILE", help="Record every frame: .asc .blf .log .trc .csv (python-can) or .mcap (JSON per message)."),
    force: bool = typer.Option(False, "--force", help="Replace an existing --log file."),
    duration: float = typer.Option(None, "--duration", metavar="S", help=f"Stop after S seconds (--check: default {DEFAULT_CHECK_S:g})."),
    check: bool = typer.Option(False, "--check", help="Health check: exit 0 only if every DBC sender is heard at its rate ±30%."),
    json_out: bool = JSON,
) -> int:
    """Watch the kart's CAN bus: one row per ID with rate, jitter, decoded signals and age.

    Examples:
      av4ev can-monitor --interface socketcan --channel can0
      av4ev can-monitor --interface slcan --channel /dev/ttyACM0 --sample-point 60 --check
      av4ev can-monitor --replay run.blf --json
    """
    from av4ev_cli.files import check_output
    from av4ev_cli.links.can_bus import WRITE_SUFFIXES
    from av4ev_cli.links.dbc import load_dbc

    env = get_env()
    if (replay is None) == (interface is None):
        raise InputError("give a bus (--interface, --channel) or --replay FILE, one of them", "can-monitor")
    if replay is not None and (channel is not None or sample_point is not None):
        raise InputError("--channel and --sample-point go with --interface, not --replay", "can-monitor")
    if realtime and replay is None:
        raise InputError("--realtime goes with --replay", "can-monitor")
    positive(bitrate, "--bitrate")
    if duration is not None:
        positive(duration, "--duration")
    elif check and replay is None:
        duration = DEFAULT_CHECK_S
    spec = load_dbc(dbc, "--dbc")
    if log is not None:
        if log.suffix.lower() not in WRITE_SUFFIXES:
            raise InputError(f"unknown log format; expected one of {', '.join(WRITE_SUFFIXES)}", f"--log {log}")
        check_output(log, inputs=[replay, dbc], force=force, where=f"--log {log}")
    live = _Live(env, spec, bitrate, enabled=env.is_terminal and not json_out, plain=not env.is_terminal and not json_out)
    try:
        end = _watch(spec, bitrate, duration, live, log, replay, realtime, (interface, channel, sample_point))
    finally:
        live.stop()
    source = f"replay {replay}" if replay is not None else f"{interface} {channel or ''}".strip()
    return _monitor_result(env, end, source, spec, bitrate, log, check, json_out)


def _watch(spec: Any, bitrate: int, duration: float | None, live: _Live, log: Path | None, replay: Path | None,
           realtime: bool, bus: tuple[Any, ...]) -> Any:
    """The replay of ``replay``, or the live bus (``bus``: interface, channel, sample point); python-can's log
    lines are never printed."""
    from av4ev_cli.links.can_monitor import monitor_live, monitor_replay
    from av4ev_cli.links.library_logs import captured

    with captured():
        if replay is not None:
            return monitor_replay(replay, spec, bitrate, duration, live.tick, log, realtime, where="--replay",
                                  log_where="--log")
        from av4ev_cli.links.can_link import CanLink

        interface, channel, sample_point = bus
        with as_flags(BUS_FLAGS):
            link = CanLink(interface, channel, bitrate, sample_point)
        return monitor_live(link, spec, duration, live.tick, log, log_where="--log")


def _monitor_result(env: Environment, end: Any, source: str, spec: Any, bitrate: int, log: Path | None, check: bool,
                    json_out: bool) -> int:
    """The monitor's JSON or its table (and the health check's verdict); the exit code."""
    from av4ev_cli.links.can_monitor import INTERRUPTED, TERMINATED
    from av4ev_cli.links.can_stats import health_check

    snap = end.snapshot
    result: dict[str, Any] = {"source": source, "ended": end.reason, **snap.as_json()}
    if log is not None:
        result["log"] = str(log)
    code = {INTERRUPTED: ExitStatus.SIGINT, TERMINATED: ExitStatus.SIGTERM}.get(end.reason, ExitStatus.OK)
    skipped = None if end.replay is None else end.replay.skipped
    if end.replay is not None:
        result["replay_skipped"] = skipped
        if end.replay.stopped:
            result["replay_stopped"] = end.replay.stopped
        if end.replay.warning:
            env.warn(shown(end.replay.warning))
    if check:
        res = health_check(snap, spec)
        result["check"] = {"ok": res.ok, "problems": res.problems}
        code = code or (ExitStatus.OK if res.ok else ExitStatus.FAILED)
    if json_out:
        env.print_json(result)
        return code
    env.console.print(_table(snap, spec, bitrate, skipped))
    if check and res.ok:
        env.info(f"check passed: every sender heard at its rate (±30%) over {snap.elapsed_s:.1f} s")
    elif check:
        env.console.print("[red]check failed:[/red]", markup=True)
        for p in res.problems:
            env.info(shown(f"  {p}"))
    return code


class _Live:
    """The rich live table on stderr (a terminal only), redrawn at each tick."""

    PLAIN_EVERY_S = 5.0

    def __init__(self, env: Environment, spec: Any, bitrate: int, enabled: bool, plain: bool = False) -> None:
        self.env, self.spec, self.bitrate = env, spec, bitrate
        self._live: Any = None
        self._plain = plain  # not a terminal: one status line every few seconds instead of the table
        self._next_plain = time.monotonic() + self.PLAIN_EVERY_S
        if enabled:
            from rich.live import Live

            self._live = Live(console=env.console, auto_refresh=False, transient=False)
            self._live.start()

    def tick(self, snap: Any) -> None:
        if self._live is not None:
            self._live.update(_table(snap, self.spec, self.bitrate), refresh=True)
        elif self._plain and time.monotonic() >= self._next_plain:
            self._next_plain = time.monotonic() + self.PLAIN_EVERY_S
            stale = [r.name or f"0x{r.id:03X}" for r in snap.rows if r.stale]
            self.env.info(shown(f"{snap.elapsed_s:.0f} s: {snap.frames} frames, load {snap.bus_load_pct:.1f}%, "
                                f"{sum(snap.error_frames.values())} error frames, {snap.dropped} dropped"
                                + (f", silent: {', '.join(stale)}" if stale else "")))

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.2f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.3g}"
    return str(v)


def _table(snap: Any, spec: Any, bitrate: int, skipped: int | None = None) -> Any:
    """The monitor's table: a header line (load, counts; ``skipped``: a replay's unreadable lines), a row per ID."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    errs = ", ".join(f"{k} {v}" for k, v in sorted(snap.error_frames.items())) or "none"
    head = Text(f"bus load {snap.bus_load_pct:.1f}% (worst-case stuffing {snap.bus_load_worst_pct:.1f}%) at "
                f"{bitrate} bit/s   frames {snap.frames}   dropped {snap.dropped}   malformed {snap.malformed}   "
                + (f"unreadable lines {skipped}   " if skipped is not None else "") + f"error frames: {errs}")
    t = Table(show_lines=False, header_style="bold")
    for col in ("ID", "name", "sender", "count", "rate Hz", "expected", "jitter ms", "age s", "signals"):
        t.add_column(col, justify="right" if col in ("count", "rate Hz", "expected", "jitter ms", "age s") else "left")
    for r in snap.rows:
        fid = f"0x{r.id:08X}" if r.extended else f"0x{r.id:03X}"
        if r.last:
            sig = "  ".join(f"{k} {_fmt(v)}{(' ' + r.units.get(k, '')) if r.units.get(k) else ''}" for k, v in r.last.items())
        else:
            sig = ""
        if r.raw is not None:
            sig = (sig + "  " if sig else "") + (f"malformed {r.malformed}, raw {r.raw}" if r.malformed else f"raw {r.raw}")
        style = "red" if r.stale else ("yellow" if r.malformed else None)
        t.add_row(fid, cell(r.name or "(unknown)"), cell(r.sender or ""), str(r.count), f"{r.rate_hz:.1f}",
                  f"{r.expected_hz:g}" if r.expected_hz else "", "" if r.jitter_ms is None else f"{r.jitter_ms:.1f}",
                  "never" if r.age_s is None else f"{r.age_s:.1f}", cell(sig), style=style)
    return Group(head, t)


def can_selftest(
    port: str = typer.Option(None, "--port", metavar="DEVICE", help="Serial port of the MCS (USB-TTL), e.g. /dev/ttyUSB0 (the default path)."),
    baud: int = typer.Option(115200, "--baud", help="Serial baud rate of the MCS link."),
    direct: bool = typer.Option(False, "--direct", help="Bench without the MCS: send 0x100 from the laptop (refused if another 0x100 sender is heard)."),
    interface: str = typer.Option(None, "--interface", help=INTERFACE_HELP + " (listens; sends only with --direct)"),
    channel: str = typer.Option(None, "--channel", help="python-can channel of the CAN adapter."),
    bitrate: int = typer.Option(50000, "--bitrate", help="Bus bitrate in bit/s (the kart: 50000)."),
    sample_point: float = typer.Option(None, "--sample-point", metavar="PCT", help="Sample point in % for slcan/pcan (the firmware: 60)."),
    dbc: Path = typer.Option(None, "--dbc", metavar="FILE", help="Another DBC instead of the shipped av4ev.dbc."),
    steer: float = typer.Option(20.0, "--steer", metavar="DEG", help="Steering sweep amplitude, shaft degrees (max 55)."),
    brake: float = typer.Option(50.0, "--brake", metavar="PSI", help="Brake step with --direct (max 150); also left applied at the end."),
    throttle: bool = typer.Option(False, "--throttle", help="Also test the drive: driven wheels OFF THE GROUND."),
    speed: float = typer.Option(1.0, "--speed", metavar="MPS", help="Speed asked with --throttle over serial."),
    throttle_pct: float = typer.Option(10.0, "--throttle-pct", metavar="PCT", help="Throttle with --throttle and --direct."),
    hold: float = typer.Option(1.5, "--hold", metavar="S", help="Seconds at each step (also the time allowed to get there)."),
    tolerance: float = typer.Option(3.0, "--tolerance", metavar="DEG", help="Steering feedback within this of the command."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Do not ask for confirmation."),
    json_out: bool = JSON,
) -> int:
    """Actuator self-test with the kart on a stand; always ends in neutral.

    By default commands go through the MCS over serial (the autonomous path) and a CAN adapter only
    listens. --direct sends 0x100 itself, for a bench where the MCS is unplugged.

    Examples:
      av4ev can-selftest --port /dev/ttyUSB0 --interface slcan --channel /dev/ttyACM0
      av4ev can-selftest --direct --interface socketcan --channel can0 --brake 60
    """
    from av4ev_cli.links.dbc import load_dbc
    from av4ev_cli.links.selftest import SelftestConfig

    env = get_env()
    _check_selftest_options(port, direct, interface, channel, steer, brake, throttle_pct, speed, hold, tolerance, baud)
    spec = load_dbc(dbc, "--dbc")
    cfg = SelftestConfig(steer_deg=steer, hold_s=hold, tol_deg=tolerance, throttle=throttle, speed_mps=speed,
                         throttle_pct=throttle_pct, brake_psi=brake)
    what = (f"send 0x100 from this laptop: steering ±{steer:g} deg, brake {brake:g} psi"
            + (f", throttle {throttle_pct:g} %" if throttle else ", throttle 0") if direct else
            f"drive the MCS over {port}: steering ±{steer:g} deg" + (f", speed {speed:g} m/s" if throttle else ""))
    if not yes:
        _confirm(env, f"The kart must be on a stand{' with the driven wheels off the ground' if throttle else ''}. "
                 f"This will {what}.")
    results = _run_selftest(env, cfg, spec, port, baud, (interface, channel, bitrate, sample_point), json_out)
    return _selftest_result(env, results, direct, json_out)


MAX_HOLD_S = 60.0  # --hold: a step longer than a minute is a typo (1e9 would hold the kart for 30 years)


def _check_selftest_options(port: str | None, direct: bool, interface: str | None, channel: str | None,
                            steer: float, brake: float, throttle_pct: float, speed: float, hold: float,
                            tolerance: float, baud: int) -> None:
    """InputError naming the option, before any device is opened."""
    from av4ev_cli.cli.options import distinct_devices, seconds

    if direct and port is not None:
        raise InputError("--direct sends on CAN; it takes no --port", "can-selftest")
    if not direct and port is None:
        raise InputError("give --port (the MCS serial link) or --direct with a CAN adapter", "can-selftest")
    if direct and interface is None:
        raise InputError("--direct needs a CAN adapter (--interface, --channel)", "can-selftest")
    if channel is not None and interface is None:
        raise InputError("--channel goes with --interface", "can-selftest")
    for value, flag, hi in ((steer, "--steer", 55.0), (brake, "--brake", 150.0), (throttle_pct, "--throttle-pct", 100.0),
                            (speed, "--speed", 5.0)):
        if not 0.0 < value <= hi:
            raise InputError(f"must be > 0 and at most {hi:g}, got {value}", flag)
    seconds(hold, "--hold", MAX_HOLD_S)
    positive(tolerance, "--tolerance")
    positive(baud, "--baud")
    distinct_devices([("--port", port), ("--channel", None if interface == "virtual" else channel)])


def _run_selftest(env: Environment, cfg: Any, spec: Any, port: str | None, baud: int, bus: tuple[Any, ...],
                  json_out: bool) -> list[Any]:
    """Open the links (``bus``: interface, channel, bitrate, sample point), run the test, close them. After a
    signal the "ended in neutral" line is said once the neutral commands went out, then the signal goes on
    (exit 130 / 143). python-can's log lines are never printed."""
    from av4ev_cli.errors import Terminated
    from av4ev_cli.links.library_logs import captured
    from av4ev_cli.links.selftest import run_selftest

    interface, channel, bitrate, sample_point = bus
    neutral = {"sent": False}
    say = env.info if not json_out else (lambda s: None)
    try:
        with captured(), contextlib.ExitStack() as links:
            can_link = None
            if interface is not None:
                with as_flags(BUS_FLAGS):
                    can_link = links.enter_context(contextlib.closing(_open_can(interface, channel, bitrate,
                                                                                sample_point)))
            mcs = None if port is None else links.enter_context(contextlib.closing(_open_mcs(port, baud)))
            return run_selftest(cfg, spec, say, mcs=mcs, can_link=can_link,
                                on_neutral=lambda: neutral.update(sent=True))
    except (KeyboardInterrupt, Terminated):
        if neutral["sent"]:
            env.info("ended in neutral: " + _neutral_text(port is None))
        raise


def _neutral_text(direct: bool) -> str:
    return "steer 0, throttle 0, brake applied" if direct else "steer 0, speed 0 (no brake at standstill)"


def _open_can(interface: str, channel: str | None, bitrate: int, sample_point: float | None) -> Any:
    from av4ev_cli.links.can_link import CanLink

    return CanLink(interface, channel, bitrate, sample_point)


def _open_mcs(port: str, baud: int) -> Any:
    from av4ev_cli.links.mcs_link import McsLink

    return McsLink(port, baud, where="--port")


def _selftest_result(env: Environment, results: list[Any], direct: bool, json_out: bool) -> int:
    """One line per subsystem (or the JSON) and how it ended; exit 1 if one failed."""
    failed = [r for r in results if r.result == "fail"]
    ended = _neutral_text(direct)
    if json_out:
        env.print_json({"mode": "direct" if direct else "serial", "ok": not failed,
                        "subsystems": [r.as_json() for r in results], "ended": f"neutral: {ended}"})
    else:
        for r in results:
            colour = {"pass": "green", "fail": "red"}.get(r.result, "yellow")
            env.console.print(f"[{colour}]{r.result:7}[/{colour}] {markup(r.name)}: {markup(r.detail)}", markup=True,
                              highlight=False)
        env.info("ended in neutral: " + ended)
    return ExitStatus.FAILED if failed else ExitStatus.OK


def _confirm(env: Environment, text: str) -> None:
    if not env.stdin_is_terminal:
        raise InputError("asks for confirmation at a terminal; give --yes to run without asking", "can-selftest")
    answer = env.ask(f"{text}\nType yes to go on: ")
    if answer.strip().lower() not in ("y", "yes"):
        raise typer.Exit(ExitStatus.FAILED)
