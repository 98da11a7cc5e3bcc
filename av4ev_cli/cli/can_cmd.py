"""``av4ev can-monitor`` (live table, logs, the pre-run health check) and ``av4ev can-selftest``."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import JSON, as_flags, positive
from av4ev_cli.errors import InputError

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
    from av4ev_cli.links.can_bus import WRITE_SUFFIXES, ReplayStats, open_bus, open_writer, read_log
    from av4ev_cli.links.can_monitor import run_live, run_replay
    from av4ev_cli.links.can_stats import BusStats, health_check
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
        check_output(log, inputs=[replay, dbc], force=force, where=f"--log {log}")

        if log.suffix.lower() not in WRITE_SUFFIXES:
            raise InputError(f"unknown log format; expected one of {', '.join(WRITE_SUFFIXES)}", f"--log {log}")
    live = _Live(env, spec, bitrate, enabled=env.is_terminal and not json_out)
    writer = None
    rstats = ReplayStats()
    source = f"replay {replay}" if replay is not None else f"{interface} {channel or ''}".strip()
    try:
        if replay is not None:
            frames = read_log(replay, rstats, realtime=realtime, where="--replay")
            first = next(frames, None)  # a file that is not a log fails here, before any output is made
            stats = BusStats(spec, bitrate)
            if log is not None:
                writer = open_writer(log, spec, "--log")
            all_frames: Any = frames if first is None else _chain(first, frames)
            end = run_replay(all_frames, stats, duration, live.tick, writer, log, rstats,
                             batch_size=1 if realtime else 2048)
        else:
            with as_flags(BUS_FLAGS):
                bus = open_bus(interface, channel, bitrate, sample_point)
            try:
                stats = BusStats(spec, bitrate, start_time=time.time())
                if log is not None:
                    writer = open_writer(log, spec, "--log")
                end = run_live(bus, stats, duration, live.tick, writer, log)
            finally:
                bus.shutdown()
    finally:
        live.stop()
        if writer is not None:
            writer.stop()
    snap = end.snapshot
    result: dict[str, Any] = {"source": source, "ended": end.reason, **snap.as_json()}
    if log is not None:
        result["log"] = str(log)
    code = 0
    if end.replay_stopped:
        env.warn(f"the replay stopped early: {end.replay_stopped}")
        result["replay_stopped"] = end.replay_stopped
    if check:
        res = health_check(snap, spec)
        result["check"] = {"ok": res.ok, "problems": res.problems}
        code = 0 if res.ok else 1
    if json_out:
        env.print_json(result)
    else:
        env.console.print(_table(snap, spec, bitrate))
        if check:
            if res.ok:
                env.info(f"check passed: every sender heard at its rate (±30%) over {snap.elapsed_s:.1f} s")
            else:
                env.console.print("[red]check failed:[/red]", markup=True)
                for p in res.problems:
                    env.info(f"  {p}")
    return code


def _chain(first: Any, rest: Any) -> Any:
    yield first
    yield from rest


class _Live:
    """The rich live table on stderr (a terminal only), redrawn at each tick."""

    def __init__(self, env: Environment, spec: Any, bitrate: int, enabled: bool) -> None:
        self.env, self.spec, self.bitrate = env, spec, bitrate
        self._live: Any = None
        if enabled:
            from rich.live import Live

            self._live = Live(console=env.console, auto_refresh=False, transient=False)
            self._live.start()

    def tick(self, snap: Any) -> None:
        if self._live is not None:
            self._live.update(_table(snap, self.spec, self.bitrate), refresh=True)

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.2f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.3g}"
    return str(v)


def _table(snap: Any, spec: Any, bitrate: int) -> Any:
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    errs = ", ".join(f"{k} {v}" for k, v in sorted(snap.error_frames.items())) or "none"
    head = Text(f"bus load {snap.bus_load_pct:.1f}% (worst-case stuffing {snap.bus_load_worst_pct:.1f}%) at "
                f"{bitrate} bit/s   frames {snap.frames}   dropped {snap.dropped}   malformed {snap.malformed}   "
                f"error frames: {errs}")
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
        t.add_row(fid, r.name or "(unknown)", r.sender or "", str(r.count), f"{r.rate_hz:.1f}",
                  f"{r.expected_hz:g}" if r.expected_hz else "", "" if r.jitter_ms is None else f"{r.jitter_ms:.1f}",
                  "never" if r.age_s is None else f"{r.age_s:.1f}", sig, style=style)
    return Group(head, t)
