"""Exit statuses, and the exceptions the core raises; the CLI maps them to exit statuses.

* :class:`InputError` -- bad file, option, sentence or frame: exit 2, one line.
* :class:`WorkFailed` -- the input was fine but the work failed: exit 1.
"""

from __future__ import annotations

from enum import IntEnum


class ExitStatus(IntEnum):
    """What ``av4ev`` exits with (docs/cli.md); the code and the tests use these names, never bare numbers."""

    OK = 0  # done (preflight: GO; a self-test: every subsystem passed)
    FAILED = 1  # the input was fine but the work failed (a check failed, a link was lost)
    USAGE = 2  # bad usage or input: one line says what, where and what was expected
    SIGINT = 130  # Ctrl-C (128 + the signal number, as shells report it)
    SIGTERM = 143  # SIGTERM


class Av4evError(Exception):
    """Base class of every error the core raises on purpose."""

    exit_code: int = ExitStatus.FAILED


class InputError(Av4evError, ValueError):
    """Bad input. ``str(err)`` is one line: where, what was wrong, what was expected."""

    exit_code = ExitStatus.USAGE

    def __init__(self, message: str, where: str | None = None) -> None:
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}" if where else message)


class WorkFailed(Av4evError, RuntimeError):
    """The input was valid but the work could not be done (solver failure, no track)."""

    exit_code = ExitStatus.FAILED


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM so that cleanup runs; the CLI exits 143."""
