"""The ``av4ev`` entry point: builds the typer app and maps errors to exit codes.

Exit codes (docs/cli.md): 0 done, 1 the work failed, 2 bad usage or input,
130 after Ctrl-C, 143 after SIGTERM.
"""

from __future__ import annotations

import signal
import sys

import typer
from rich.markup import escape

from av4ev_cli import __version__
from av4ev_cli.cli import drive_cmd, emulate_cmd, log_cmd, raceline_cmd, record_cmd, track_cmd
from av4ev_cli.cli.env import get_env
from av4ev_cli.errors import EXIT_SIGINT, EXIT_SIGTERM, Av4evError, Terminated

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

app = typer.Typer(
    name="av4ev",
    help="Track-day toolkit for the AV4EV autonomous electric go-kart.\n\n"
    "Example: av4ev track show purdue-gp",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        get_env().out.write(f"av4ev {__version__}\n")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version and exit."),
) -> None:
    """Track-day toolkit for the AV4EV autonomous electric go-kart."""


# --- commands: one module each -------------------------------------------
app.add_typer(track_cmd.app, name="track")
# (further commands register here)
app.command("optimize-raceline")(raceline_cmd.optimize_raceline)
app.command("record-waypoints")(record_cmd.record_waypoints)
app.command("emulate")(emulate_cmd.emulate)
app.command("drive")(drive_cmd.drive)
app.add_typer(log_cmd.app, name="log")


# Options that take an optional value (``--gpsd [HOST:PORT]``): click has no such
# thing, so ``--gpsd X`` is rewritten to the command's value option (``--gpsd-server X``)
# before parsing. A following word that starts with "-" is the next option, not a value.
OPTIONAL_VALUES: dict[str, dict[str, str]] = {"record-waypoints": record_cmd.OPTIONAL_VALUES}


def expand_optional_values(argv: list[str]) -> list[str]:
    """``--flag VALUE`` / ``--flag=VALUE`` to ``--value-option VALUE`` for OPTIONAL_VALUES."""
    table = next((OPTIONAL_VALUES[a] for a in argv if a in OPTIONAL_VALUES), None)
    if not table:
        return argv
    out: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        name, eq, value = arg.partition("=")
        if name in table and eq:
            out += [table[name], value]
        elif arg in table and i + 1 < len(argv) and not argv[i + 1].startswith("-"):
            out += [table[arg], argv[i + 1]]
            i += 1
        else:
            out.append(arg)
        i += 1
    return out


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Run ``av4ev`` with ``argv`` (default: sys.argv[1:]); returns the exit code."""
    env = get_env()
    old = None
    try:
        old = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread
        pass
    try:
        args = expand_optional_values(list(sys.argv[1:] if argv is None else argv))
        rv = app(args=args, prog_name="av4ev", standalone_mode=False)
        return int(rv) if isinstance(rv, int) else EXIT_OK
    except typer.Exit as exc:
        return int(exc.exit_code)
    except typer.TyperException as exc:  # usage errors: one line, exit 2
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        env.console.print(f"[red]error:[/red] {escape(exc.format_message())}{escape(hint)}",
                          markup=True, highlight=False, soft_wrap=True)
        return EXIT_USAGE if exc.exit_code == 2 else int(exc.exit_code)
    except typer.Abort:
        return EXIT_SIGINT
    except Av4evError as exc:
        env.console.print(f"[red]error:[/red] {escape(str(exc))}", markup=True, highlight=False, soft_wrap=True)
        return exc.exit_code
    except KeyboardInterrupt:
        env.console.print("interrupted", markup=False)
        return EXIT_SIGINT
    except Terminated:
        env.console.print("terminated", markup=False)
        return EXIT_SIGTERM
    except BrokenPipeError:
        return EXIT_FAILED
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)


if __name__ == "__main__":
    sys.exit(main())
