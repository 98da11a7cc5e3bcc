"""Options shared by several commands: one name, one help text, one parser (docs/cli.md)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterable, Iterator
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from av4ev_cli import files
from av4ev_cli.errors import InputError

if TYPE_CHECKING:
    from av4ev_cli.geo import Origin


class Mode(StrEnum):
    """``--mode`` of drive and preflight: pursuit (the race line on GNSS + IMU) or reactive (the camera's gap)."""

    pursuit = "pursuit"
    reactive = "reactive"


class Projection(StrEnum):
    """``--projection``: how latitude/longitude map to local metres (geo.PROJECTIONS)."""

    enu = "enu"
    equirectangular = "equirectangular"


def parse_origin_opt(text: str | None) -> Origin | None:
    """``--origin LAT,LON[,ALT]`` parsed (geo, and so numpy, imported only when it is given)."""
    if text is None:
        return None
    from av4ev_cli.geo import parse_origin

    return parse_origin(text, "--origin")


JSON = typer.Option(False, "--json", help="Print one JSON object on stdout and nothing else there.")
PLOT = typer.Option(None, "--plot", metavar="OUT.png", dir_okay=False,
                    help="Write a plot; the suffix picks the format: .png, .svg or .pdf.")
FORCE = typer.Option(False, "--force", help="Replace output files that already exist.")


def positive(value: float, option: str) -> float:
    """InputError unless value is a finite number > 0."""
    if not (value == value and value > 0 and value != float("inf")):
        raise InputError(f"must be a finite number > 0, got {value}", option)
    return value


def seconds(value: float, option: str, max_s: float) -> float:
    """InputError unless ``value`` is a finite number of seconds > 0 and at most ``max_s``."""
    positive(value, option)
    if value > max_s:
        raise InputError(f"must be at most {max_s:g} s, got {value:g}", option)
    return value


def one_of(value: str, choices: tuple[str, ...] | list[str], option: str) -> str:
    """InputError unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise InputError(f"expected one of {', '.join(choices)}, got {value!r}", option)
    return value


def check_output(
    path: Path,
    option: str,
    *,
    inputs: Iterable[Path | str | None] = (),
    force: bool = False,
    update: bool = False,
    make_folder: bool = False,
) -> Path:
    """files.check_output under the command's flag, before any work: ``-o x.csv: exists; add --force ...``."""
    where = f"{option} {path}"
    try:
        return files.check_output(path, inputs=inputs, force=force, update=update, make_folder=make_folder,
                                  where=where)
    except files.OutputExists as exc:
        raise output_exists(exc, where) from None


def output_exists(exc: files.OutputExists, where: str | None = None) -> InputError:
    """The one wording of an output that exists and was not to be replaced, with the flag that replaces it.

    ``where``: how the command names the output (``-o x.csv``); default the path.
    """
    return InputError("exists; add --force to replace it", where or exc.where or str(exc.path))


def check_plot(path: Path, *, inputs: Iterable[Path | str | None] = (), force: bool = False) -> Path:
    """``--plot`` checked before any work: suffix png/svg/pdf, then as any output."""
    from av4ev_cli.plotting import plot_format

    plot_format(path, f"--plot {path}")
    return check_output(path, "--plot", inputs=inputs, force=force)


def distinct_outputs(outputs: Iterable[tuple[str, Path | None]]) -> None:
    """InputError if two outputs of one command are the same file (``-o x.png --plot x.png``)."""
    seen: list[tuple[str, Path]] = []
    for option, path in outputs:
        if path is None:
            continue
        for other, p in seen:
            if files.same_file(p, path):
                raise InputError(f"is the same file as {other} {p}; give each output its own file",
                                 f"{option} {path}")
        seen.append((option, path))


def run_output(cwd: Path, given: Path | None, name: str, suffix: str, *, inputs: Iterable[Path | str | None] = (),
               force: bool = False) -> Path:
    """A run's log (``--log``), checked before any work; without one ``runs/<UTC time>-<name><suffix>``
    below ``cwd`` (``-2``, ``-3`` ... when two runs share a second; the folder is made)."""
    import datetime as dt

    if given is not None:
        files.check_output(given, inputs=inputs, force=force, where=f"--log {given}")
        return given
    stamp = dt.datetime.now(dt.UTC).strftime("%Y%m%d-%H%M%S")
    path, n = cwd / "runs" / f"{stamp}-{name}{suffix}", 2
    while path.exists():
        path, n = cwd / "runs" / f"{stamp}-{name}-{n}{suffix}", n + 1
    files.check_output(path, inputs=inputs, force=force, make_folder=True, where=f"--log {path}")
    return path


def distinct_devices(devices: Iterable[tuple[str, str | None]], may_share: Iterable[tuple[str, str]] = ()) -> None:
    """InputError if two device options name one device (``--rtcm-port`` = ``--mcs-port`` would send
    the corrections into the MCS's command link). ``may_share``: pairs of options that may (the
    receiver takes its RTCM on its NMEA port)."""
    allowed = {frozenset(p) for p in may_share}
    seen: list[tuple[str, str]] = []
    for option, dev in devices:
        if dev is None or (dev.isdigit() and option == "--camera"):  # a camera index is no file
            continue
        for other, d in seen:
            if frozenset((option, other)) not in allowed and files.same_file(d, dev):
                raise InputError(f"is the same device as {other} {d}; each device has its own port",
                                 f"{option} {dev}")
        seen.append((option, dev))


@contextlib.contextmanager
def as_flags(names: dict[str, str]) -> Iterator[None]:
    """Re-raise the core's InputErrors under the command's flag names.

    The core names its parameters (``InputError(msg, where="step_m")``); a command maps
    them to what the user typed: ``with as_flags({"step_m": "--step"}): optimize(...)``.
    """
    try:
        yield
    except InputError as exc:
        if exc.where in names:
            raise InputError(exc.detail, names[exc.where]) from None
        raise
