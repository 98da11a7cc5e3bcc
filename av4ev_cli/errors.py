"""Exceptions the core raises; the CLI maps them to exit codes.

* :class:`InputError` -- bad file, option, sentence or frame: exit 2, one line.
* :class:`WorkFailed` -- the input was fine but the work failed: exit 1.
"""

from __future__ import annotations

EXIT_SIGINT, EXIT_SIGTERM = 130, 143  # 128 + signal number, as shells report them


class Av4evError(Exception):
    """Base class of every error the core raises on purpose."""

    exit_code = 1


class InputError(Av4evError, ValueError):
    """Bad input. ``str(err)`` is one line: where, what was wrong, what was expected."""

    exit_code = 2

    def __init__(self, message: str, where: str | None = None) -> None:
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}" if where else message)


class WorkFailed(Av4evError, RuntimeError):
    """The input was valid but the work could not be done (solver failure, no track)."""

    exit_code = 1


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM so that cleanup runs; the CLI exits 143."""
