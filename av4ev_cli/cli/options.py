"""Options shared by several commands: one name, one help text, one parser (docs/cli.md)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import typer

from av4ev_cli.errors import InputError
from av4ev_cli.geo import Origin, parse_origin


def origin_option(help_extra: str = "") -> Origin | None:
    return typer.Option(None, "--origin", metavar="LAT,LON[,ALT]",
                        help="WGS84 origin of the local frame, degrees and metres." + help_extra)


def parse_origin_opt(text: str | None) -> Origin | None:
    return None if text is None else parse_origin(text, "--origin")


JSON = typer.Option(False, "--json", help="Print one JSON object on stdout and nothing else there.")
OUTPUT = typer.Option(..., "-o", "--output", help="File to write.", dir_okay=False)
PLOT = typer.Option(None, "--plot", metavar="OUT.png", help="Write a PNG plot.", dir_okay=False)


def positive(value: float, option: str) -> float:
    """InputError unless value is a finite number > 0."""
    if not (value == value and value > 0 and value != float("inf")):
        raise InputError(f"must be a finite number > 0, got {value}", option)
    return value


def one_of(value: str, choices: tuple[str, ...] | list[str], option: str) -> str:
    """InputError unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise InputError(f"expected one of {', '.join(choices)}, got {value!r}", option)
    return value


def writable(path: Path, option: str) -> Path:
    """InputError if the folder of ``path`` does not exist or ``path`` is a folder."""
    if path.is_dir():
        raise InputError("is a folder, expected a file name", f"{option} {path}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"folder {parent} does not exist", f"{option} {path}")
    return path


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
