"""Ctrl-C and SIGTERM as exceptions in the main thread, but never from inside a native library's callback.

The CLI's signal handlers call :func:`deliver`: it raises the exception at once (``KeyboardInterrupt``,
:class:`~av4ev_cli.errors.Terminated`), so that every ``finally`` runs and the kart gets its stops. Inside a
:data:`held` block it keeps the exception instead and raises it when the outermost block ends. A run's log is
written by the Foxglove SDK, which calls back into Python to write its bytes (:class:`~av4ev_cli.log.log_file.
LogFile`): an exception raised in that callback fails the write, and the SDK then refuses every later write, the
closing summary included (the log was left unfinished, exit 1 instead of 143). Only the main thread's blocks
count: the signal handlers run there.

An interrupt raised while Python runs a finaliser or a weakref callback (SQLAlchemy's, inside Optuna's
storage) is printed as "Exception ignored" and dropped: the Ctrl-C was lost and the command went on. The
CLI installs :func:`unraisable_hook`, which keeps such an interrupt, and the long loops (drive's ticks, a
campaign's rows, tune's trials) call :func:`raise_swallowed` where it is safe to stop.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from types import TracebackType
from typing import Any

from av4ev_cli.errors import Terminated

_MAIN = threading.main_thread().ident


class _Held:
    """``with held:``: signals delivered in the block are raised when the outermost block ends."""

    def __init__(self) -> None:
        self.depth = 0
        self.pending: BaseException | None = None

    def __enter__(self) -> None:
        if threading.get_ident() == _MAIN:
            self.depth += 1

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if threading.get_ident() != _MAIN:
            return
        self.depth -= 1
        if self.depth == 0 and self.pending is not None:
            pending, self.pending = self.pending, None
            if exc is None or isinstance(exc, Exception):  # (an interrupt already on its way wins)
                raise pending


held = _Held()


def deliver(exc: BaseException) -> None:
    """What a signal handler calls: raise ``exc`` now, or inside a :data:`held` block when it ends."""
    if held.depth > 0:
        if held.pending is None:
            held.pending = exc
        return
    raise exc


_swallowed: list[BaseException] = []  # an interrupt a finaliser dropped, until a loop raises it


def unraisable_hook(previous: Callable[[Any], None]) -> Callable[[Any], None]:
    """A ``sys.unraisablehook`` that keeps a dropped Ctrl-C or SIGTERM for :func:`raise_swallowed` (and says
    nothing: the interrupt is not lost); anything else goes to ``previous``."""

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt | Terminated):
            if not _swallowed:
                _swallowed.append(unraisable.exc_value)
            return
        previous(unraisable)

    return hook


def raise_swallowed() -> None:
    """Raise the interrupt a finaliser dropped, if any (call it where a long loop may stop)."""
    if _swallowed:
        raise _swallowed.pop()


def forget_swallowed() -> None:
    """Drop a kept interrupt (a command's end: the next command starts clean)."""
    _swallowed.clear()


def install_unraisable_hook() -> Callable[[Any], None]:
    """Install :func:`unraisable_hook` over the current hook; returns the one to put back."""
    previous = sys.unraisablehook
    sys.unraisablehook = unraisable_hook(previous)
    return previous
