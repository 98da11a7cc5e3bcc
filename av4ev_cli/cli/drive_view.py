"""``av4ev drive``'s terminal: the live view, the space bar, the ARM prompt, the preflight table and the summary
table; and the :class:`~av4ev_cli.session.drive_request.Operator` through which a session reaches them."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from typing import Any

from av4ev_cli.cli.env import Environment
from av4ev_cli.cli.options import as_flags
from av4ev_cli.errors import InputError
from av4ev_cli.session.drive_request import Step

KART_FLAGS = {"mcs_port": "--mcs-port", "camera": "--camera", "port": "--gnss-port", "baud": "--gnss-baud",
              "server": "--gpsd", "imu_port": "--imu-port"}


class TerminalOperator:
    """The session's operator at a terminal (``json_out``: stdout keeps the one JSON line)."""

    def __init__(self, env: Environment, json_out: bool) -> None:
        self.env, self.json_out = env, json_out

    def warn(self, message: str) -> None:
        self.env.warn(message)

    def busy(self, message: str) -> Any:
        return self.env.status(message)

    @contextlib.contextmanager
    def named(self, step: Step) -> Iterator[None]:
        """The core's parameter names of each step as the options the operator typed."""
        with as_flags(self._flags(step)):
            yield

    @staticmethod
    def _flags(step: Step) -> dict[str, str]:
        if step == "files":
            return {"sim_fault": "--sim-fault"}
        if step == "race line":
            return {"max_speed_mps": "--max-speed"}
        if step == "corrections":
            from av4ev_cli.cli.ntrip_cmd import NTRIP_FLAGS

            return {**NTRIP_FLAGS, "rtcm_port": "--rtcm-port"}
        if step == "preflight":
            from av4ev_cli.cli.preflight_cmd import FLAGS

            return FLAGS
        return KART_FLAGS

    def kill_switch_answer(self, tested: bool) -> str:
        from av4ev_cli.cli.preflight_cmd import kill_switch_answer

        return kill_switch_answer(self.env, tested, may_ask=True)

    def preflight_started(self, duration_s: float) -> None:
        if not self.json_out:
            self.env.info(f"preflight: listening for {duration_s:g} s before arming ...")

    def preflight_done(self, result: Any) -> None:
        if not self.json_out or not result.ok:
            from av4ev_cli.cli.preflight_cmd import print_result

            print_result(self.env, result)


def arm_at_terminal(env: Environment, arm: Any, at_once: bool) -> None:
    """Nothing goes to the MCS until the operator arms (or --arm): ``arm`` arms the kart."""
    if not at_once:
        answer = env.ask("[bold]The kart will drive.[/bold] Kill switch in hand? Type ARM and press Enter "
                         "(anything else aborts): ")
        if answer.strip() != "ARM":
            raise InputError("not armed; nothing was sent to the kart", "--backend kart")
    arm()
    env.info("armed")


def drive_with_view(env: Environment, session: Any, mode: str, backend: str, json_out: bool) -> Any:
    """Run the session under the live view and the space bar (on a terminal); the run's result."""
    with LiveView(env, mode, backend, enabled=env.is_terminal and not json_out,
                  corrections=session.corrections) as view, \
            SpaceBar(env, enabled=env.is_terminal, on_rearm=session.arm) as space:
        def ntrip_note(message: str) -> None:
            view.ntrip_note = message
            if not view.enabled:
                env.warn(message)

        return session.run(should_stop=space.pressed, status=view.update, ntrip_note=ntrip_note)


class SpaceBar:
    """On a terminal, the space bar (or q) stops the kart at once: a thread reads single keys from stdin.

    On the kart, capital A re-arms after a safety stop (``on_rearm``).
    """

    def __init__(self, env: Any, enabled: bool, on_rearm: Any = None) -> None:
        import threading

        self.stream = env.in_stream
        self.enabled = enabled and env.stdin_is_terminal
        self._event = threading.Event()
        self._done = threading.Event()
        self._saved: Any = None
        self._thread: Any = None
        self._on_rearm = on_rearm

    def pressed(self) -> bool:
        return self._event.is_set()

    def __enter__(self) -> SpaceBar:
        if not self.enabled:
            return self
        import termios
        import threading
        import tty

        fd = self.stream.fileno()
        try:
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        except termios.error:
            self.enabled = False
            return self
        self._thread = threading.Thread(target=self._read, args=(fd,), name="space-bar", daemon=True)
        self._thread.start()
        return self

    def _read(self, fd: int) -> None:
        import os
        import select

        while not self._done.is_set():
            ready, _, _ = select.select([fd], [], [], 0.05)
            if ready:
                try:
                    key = os.read(fd, 1)
                except OSError:
                    return
                if key in (b" ", b"q", b"Q"):
                    self._event.set()
                    return
                if key == b"A" and self._on_rearm is not None:
                    self._on_rearm()

    def __exit__(self, *exc: object) -> None:
        if not self.enabled:
            return
        import termios

        self._done.set()
        if self._thread is not None:
            self._thread.join(0.5)
        if self._saved is not None:
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)


def _signed_s(value: float | None) -> str:
    """A delta (s) as +0.42 s (slower) or -0.42 s (faster); '-' when there is none."""
    return "-" if value is None or not math.isfinite(value) else f"{value:+.2f} s"


def _delta_text(st: dict) -> str:
    """The running lap's predicted delta against the best lap so far and against the plan (+ is slower)."""
    return (f"{_signed_s(st.get('delta_best_s'))} vs best lap   {_signed_s(st.get('delta_plan_s'))} vs plan")


class LiveView:
    """The live rich view on stderr (terminal only): mode, lap and sector times, speed, steer, ages, warnings."""

    def __init__(self, env, mode: str, backend: str, enabled: bool, corrections: Any = None) -> None:
        self.env, self.mode, self.backend, self.enabled = env, mode, backend, enabled
        self.corrections = corrections  # gnss.corrections.Corrections with --ntrip: its counters get rows
        self.ntrip_note = "-"  # the caster's last drop or reconnect (set by the drive's status hook)
        self._live: Any = None
        self._last = 0.0

    def __enter__(self) -> LiveView:
        if self.enabled:
            from rich.live import Live

            self._live = Live(console=self.env.console, refresh_per_second=4, transient=True)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)

    def update(self, st: dict) -> None:
        import time

        if self._live is None or time.monotonic() - self._last < 0.25:
            return
        self._last = time.monotonic()
        from rich.table import Table

        tb = Table(show_header=False, title=f"av4ev drive {self.mode} -- {self.backend} (space or Ctrl-C stops)")
        laps = ", ".join(f"{v:.2f}" for v in st["lap_times_s"]) or "-"
        tb.add_row("time", f"{st['t_s']:.1f} s   lap {min(st['lap'], st['laps'])}/{st['laps']}   laps {laps} s")
        tb.add_row("sectors", " / ".join(f"{v:.2f}" for v in st["sectors_s"]) or "-")
        tb.add_row("delta", _delta_text(st))
        tb.add_row("speed", f"{st['speed_mps']:.2f} m/s (cmd {st['cmd_speed_mps']:.2f})   steer {st['steer_deg']:+.1f} deg")
        tb.add_row("sensor ages", "  ".join(f"{k} {v * 1e3:.0f} ms" for k, v in st["ages_s"].items()))
        tb.add_row("loop", f"{st['latency_ms']:.2f} ms   XTE {st['xte_m']:.2f} m   off-track {st['off_track']}")
        if self.corrections is not None:
            for k, v in self.corrections.rows():
                tb.add_row(k, v)
            tb.add_row("NTRIP", self.ntrip_note)
        warn = "STOPPED: " + ", ".join(st["causes"]) if st["stopped"] else "-"
        if "disarmed" in st["causes"]:
            warn += " -- press A (shift-a) to arm again"
        tb.add_row("warnings", f"[red]{warn}[/red]" if st["stopped"] else warn)
        self._live.update(tb)



def print_summary(env: Environment, s: dict) -> None:
    """The run's summary as a table on the terminal."""
    from rich.table import Table

    table = Table(show_header=False, title=f"drive {s['mode']} ({s['backend']}), ended: {s['ended']}")
    laps = ", ".join(f"{v:.2f}" for v in s["lap_times_s"]) or "-"
    rows = [
        ("laps", f"{s['laps_completed']}: {laps} s (race line profile {s['raceline_lap_time_s']:.2f} s)"),
        ("sectors", "; ".join(" / ".join(f"{v:.2f}" for v in lap) for lap in s["sector_times_s"]) or "-"),
        ("off-track events", str(s["off_track_events"])),
        ("cross-track error", f"RMS {s['rms_cross_track_error_m']} m, max {s['max_cross_track_error_m']} m"),
        ("stops", ", ".join(f"{x['reason']} at {x['t_s']:.2f} s" for x in s["stops"]) or "none"),
        ("speed", f"{s['sim_speed_factor']}x real time, loop p99 {s['loop_latency_p99_ms']} ms"),
        ("log", s["log_path"]),
    ]
    for k, v in rows:
        table.add_row(k, v)
    env.console.print(table)
