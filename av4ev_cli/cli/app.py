"""The ``av4ev`` entry point: builds the typer app and maps errors to exit codes.

Exit codes (docs/cli.md): 0 done, 1 the work failed, 2 bad usage or input,
130 after Ctrl-C, 143 after SIGTERM.

Commands are registered lazily (:data:`COMMANDS`): a command's module, and the
libraries it needs, are imported only when that command runs or shows its own
help, so ``av4ev --help`` and ``--version`` stay instant.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import signal
import sys
from collections.abc import Iterator
from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup

from av4ev_cli import __version__
from av4ev_cli.cli.env import get_env
from av4ev_cli.errors import Av4evError, ExitStatus, Terminated
from av4ev_cli.interrupts import deliver, forget_swallowed, install_unraisable_hook

HELP_NAMES = ["-h", "--help"]

# name -> (module, attribute: a typer.Typer or a command function, one-line help for `av4ev --help`).
# tests/cli/test_app.py checks the one-line help against the command's own docstring.
COMMANDS: dict[str, tuple[str, str, str]] = {
    "track": ("av4ev_cli.cli.track_cmd", "app", "List, show, check and import track files."),
    "optimize-raceline": ("av4ev_cli.cli.raceline_cmd", "optimize_raceline",
                          "Optimise a race line (the fastest lap by default) and its speed profile; report the lap time."),
    "record-waypoints": ("av4ev_cli.cli.record_cmd", "record_waypoints",
                         "Record a track (centre line or an edge) from GNSS while the kart goes round."),
    "calibrate-bev": ("av4ev_cli.cli.calibrate_cmd", "calibrate_bev",
                      "Fit the camera's bird's-eye-view homography from ground points (tape measure and cones) or a board."),
    "tune-grass": ("av4ev_cli.cli.tune_cmd", "tune_grass",
                   "Choose the grass threshold tau on the paper's 0.6 g - b scale and store it in a calibration."),
    "perceive": ("av4ev_cli.cli.perceive_cmd", "perceive",
                 "Run the paper's grass -> BEV -> 361-ray scan pipeline on one frame and show what the kart sees."),
    "preflight": ("av4ev_cli.cli.preflight_cmd", "preflight",
                  "Go/no-go before the kart moves: every device, file and the laptop checked at once."),
    "can-monitor": ("av4ev_cli.cli.can_cmd", "can_monitor",
                    "Watch the kart's CAN bus: one row per ID with rate, jitter, decoded signals and age."),
    "can-selftest": ("av4ev_cli.cli.can_cmd", "can_selftest",
                     "Actuator self-test with the kart on a stand; always ends in neutral."),
    "emulate": ("av4ev_cli.cli.emulate_cmd", "emulate",
                "Run a software kart: the MCS on a serial pty and the CAN bus on an SLCAN pty."),
    "bench": ("av4ev_cli.cli.bench_cmd", "app", "Time a pipeline on this machine."),
    "raceline": ("av4ev_cli.cli.raceline_compare_cmd", "app", "Race-line tools: compare lines from any tool on a track."),
    "drive": ("av4ev_cli.cli.drive_cmd", "drive",
              "Drive the kart round the track: pursuit or reactive, on the simulator (or replay a --log-raw log)."),
    "log": ("av4ev_cli.cli.log_cmd", "app", "Look into drive logs and ROS 2 recordings; export a log as a ROS 2 bag."),
    "ntrip": ("av4ev_cli.cli.ntrip_cmd", "app", "NTRIP caster tools."),
    "laps": ("av4ev_cli.cli.laps_cmd", "laps",
             "Lap and sector times of drive logs and GNSS recordings, against the plan and each other."),
    "campaign": ("av4ev_cli.cli.campaign_cmd", "campaign",
                 "Run a matrix of simulated drives (tracks x faults x vary grid x seeds): is a config safe, which "
                 "gains are best."),
    "tune": ("av4ev_cli.cli.tune_study_cmd", "tune",
             "Tune drive config keys with Optuna over a spec's simulated runs; write the best config."),
    # (further commands register here)
}

# Options that take an optional value (``--gpsd [HOST:PORT]``): click has no such
# thing, so ``--gpsd X`` is rewritten to the command's value option (``--gpsd-server X``)
# before parsing. A following word that starts with "-" is the next option, not a value.
# command -> module whose OPTIONAL_VALUES maps each such flag to its value option.
OPTIONAL_VALUES: dict[str, str] = {"record-waypoints": "av4ev_cli.cli.record_cmd"}

_debug = {"on": False}  # set by --debug / AV4EV_DEBUG=1 (the root callback) before a command runs


def optional_values(command: str) -> dict[str, str]:
    """The ``--flag -> --value-option`` table of ``command`` (empty if it has none)."""
    module = OPTIONAL_VALUES.get(command)
    return dict(importlib.import_module(module).OPTIONAL_VALUES) if module else {}


def expand_optional_values(argv: list[str]) -> list[str]:
    """``--flag VALUE`` / ``--flag=VALUE`` to ``--value-option VALUE`` for OPTIONAL_VALUES."""
    return _expand(argv)[0]


def _expand(argv: list[str]) -> tuple[list[str], dict[str, str]]:
    """The rewritten arguments, and ``{value option: flag the user typed}`` for each rewrite made."""
    command = next((a for a in argv if a in OPTIONAL_VALUES), None)
    table = optional_values(command) if command else {}
    if not table:
        return argv, {}
    out: list[str] = []
    typed: dict[str, str] = {}
    i = 0
    while i < len(argv):
        arg = argv[i]
        name, eq, value = arg.partition("=")
        if name in table and eq:
            out += [table[name], value]
            typed[table[name]] = name
        elif arg in table and i + 1 < len(argv) and not argv[i + 1].startswith("-"):
            out += [table[arg], argv[i + 1]]
            typed[table[arg]] = arg
            i += 1
        else:
            out.append(arg)
        i += 1
    return out, {v: f for v, f in typed.items() if v not in argv}  # not if the user typed the value option too


def _tidy_help(cmd: Any, optional: dict[str, str]) -> None:
    """Flags show no ``<bool>`` placeholder; an optional-value flag shows ``[VALUE]`` of its value option."""
    help_opt = cmd.get_help_option(cmd.context_class(cmd, help_option_names=HELP_NAMES))
    params = [*cmd.params, *([help_opt] if help_opt is not None else [])]
    metavars = {o: p.metavar for p in params for o in p.opts}
    for p in params:
        if getattr(p, "is_flag", False) and p.metavar is None:
            value_opt = next((optional[o] for o in p.opts if o in optional), None)
            p.metavar = f"[{metavars.get(value_opt) or 'VALUE'}]" if value_opt else ""
    for sub in getattr(cmd, "commands", {}).values():
        _tidy_help(sub, optional)


def _load(name: str) -> Any:
    """The click command of ``name``, built as if registered on the root app."""
    module, attr, _ = COMMANDS[name]
    obj = getattr(importlib.import_module(module), attr)
    holder = typer.Typer(rich_markup_mode="rich", add_completion=False)
    if isinstance(obj, typer.Typer):
        holder.add_typer(obj, name=name)
    else:
        holder.command(name)(obj)
    holder.callback()(lambda: None)  # a group, so the command keeps its name
    cmd = typer.main.get_command(holder).commands[name]  # type: ignore[attr-defined]
    _tidy_help(cmd, optional_values(name))
    return cmd


class _Interrupted(Exception):
    """Ctrl-C inside a command, carried past typer (which would end it silently with 130)."""


class LazyGroup(TyperGroup):
    """The root group: commands of :data:`COMMANDS` are imported when first used.

    While the root's help (or a completion of command names) is formed, a command
    not yet imported is listed from its one-line help in the table.
    """

    _listing = False

    def list_commands(self, ctx: Any) -> list[str]:
        return sorted(set(self.commands) | set(COMMANDS))

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        if cmd_name in self.commands:
            return self.commands[cmd_name]
        if cmd_name not in COMMANDS:
            return None
        if self._listing:
            short = COMMANDS[cmd_name][2]
            return TyperCommand(cmd_name, help=short, short_help=short)
        cmd = self.commands[cmd_name] = _load(cmd_name)
        return cmd

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt as exc:  # typer would turn it into a silent exit 130
            raise _Interrupted() from exc

    @contextlib.contextmanager
    def _listing_only(self) -> Iterator[None]:
        """While the root's help or a completion is formed: commands not yet imported are listed, not loaded."""
        self._listing = True
        try:
            yield
        finally:
            self._listing = False

    def format_help(self, ctx: Any, formatter: Any) -> Any:
        with self._listing_only():
            return super().format_help(ctx, formatter)

    def shell_complete(self, ctx: Any, incomplete: str) -> Any:
        with self._listing_only():
            return super().shell_complete(ctx, incomplete)


app = typer.Typer(
    name="av4ev",
    cls=LazyGroup,
    help="Track-day toolkit for the AV4EV autonomous electric go-kart.\n\n"
    "Example: av4ev track show purdue-gp",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
    rich_markup_mode="rich",
    context_settings={"help_option_names": HELP_NAMES},
)


def _version(value: bool) -> None:
    if value:
        get_env().out.write(f"av4ev {__version__}\n")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
    debug: bool = typer.Option(False, "--debug", envvar="AV4EV_DEBUG",
                               help="Print the full traceback of an unexpected error (or set AV4EV_DEBUG=1)."),
) -> None:
    """Track-day toolkit for the AV4EV autonomous electric go-kart."""
    _debug["on"] = debug


def _on_sigterm(signum: int, frame: object) -> None:
    deliver(Terminated())  # (held while a log is being written: raised when the write is done)


def _on_sigint(signum: int, frame: object) -> None:
    deliver(KeyboardInterrupt())


_typed: dict[str, str] = {}  # value option -> the optional-value flag the user typed (this run)


def _say_error(message: str) -> None:
    """``error: message`` on stderr, naming options as the user typed them; the text is printed literally
    (it may quote a caster, a receiver or a log: control characters escaped, no markup read)."""
    from av4ev_cli.cli.literal import markup

    for value_opt, flag in _typed.items():
        message = message.replace(value_opt, flag)

    get_env().console.print(f"[red]error:[/red] {markup(message)}", markup=True, highlight=False, soft_wrap=True)


def _with_force_hint(exc: Av4evError) -> str:
    """The message; an existing output the command did not word is worded as options.output_exists does."""
    from av4ev_cli.files import OutputExists

    if isinstance(exc, OutputExists):
        from av4ev_cli.cli.options import output_exists

        return str(output_exists(exc))
    return str(exc)


def _unexpected(exc: Exception) -> int:
    """An error no code raised on purpose: one line and a hint, or the traceback with --debug."""
    if _debug["on"] or os.environ.get("AV4EV_DEBUG", "").strip().lower() in ("1", "true", "yes", "on"):
        import traceback

        get_env().err_stream.write("".join(traceback.format_exception(exc)))
    else:
        _say_error(f"unexpected {type(exc).__name__}: {exc} (a bug; rerun as 'av4ev --debug ...' or with "
                   "AV4EV_DEBUG=1 for the traceback)")
    return ExitStatus.FAILED


def _run(args: list[str]) -> int:
    try:
        cmd = typer.main.get_command(app)
        _tidy_help(cmd, {})
        rv = cmd.main(args=args, prog_name="av4ev", standalone_mode=False)
        return int(rv) if isinstance(rv, int) else ExitStatus.OK
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.TyperException as exc:  # usage errors: one line, exit 2
        if type(exc).__name__ == "NoArgsIsHelpError":  # `av4ev`, `av4ev track`: the help was printed, that is all
            return ExitStatus.OK
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        one_line = " ".join(exc.format_message().split())  # click lists choices on lines of their own
        _say_error(f"{one_line}{hint}")
        code = int(getattr(exc, "exit_code", ExitStatus.USAGE))
        return ExitStatus.USAGE if code == ExitStatus.USAGE else code
    except typer.Abort:  # end of input at a prompt
        return ExitStatus.SIGINT


def main(argv: list[str] | None = None) -> int:
    """Run ``av4ev`` with ``argv`` (default: sys.argv[1:]); returns the exit code."""
    env = get_env()
    _debug["on"] = False
    old = old_int = None
    forget_swallowed()
    old_hook = install_unraisable_hook()  # a Ctrl-C a finaliser dropped is kept, not lost
    with contextlib.suppress(ValueError):  # not the main thread
        old = signal.signal(signal.SIGTERM, _on_sigterm)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # (not when Ctrl-C is ignored)
            old_int = signal.signal(signal.SIGINT, _on_sigint)
    try:
        args, typed = _expand(list(sys.argv[1:] if argv is None else argv))
        _typed.clear()
        _typed.update(typed)
        return _run(args)
    except Av4evError as exc:
        _say_error(_with_force_hint(exc))
        return exc.exit_code
    except (KeyboardInterrupt, _Interrupted):
        env.console.print("interrupted", markup=False)
        return ExitStatus.SIGINT
    except Terminated:
        env.console.print("terminated", markup=False)
        return ExitStatus.SIGTERM
    except BrokenPipeError:
        return ExitStatus.FAILED
    except Exception as exc:  # noqa: BLE001 - the last resort: one line, not a traceback
        return _unexpected(exc)
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
        sys.unraisablehook = old_hook
        forget_swallowed()


if __name__ == "__main__":
    sys.exit(main())
