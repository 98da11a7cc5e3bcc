"""Ctrl-C and SIGTERM as exceptions in the main thread, but never from inside a native library's callback.

The CLI's signal handlers call :func:`deliver`: it raises the exception at once (``KeyboardInterrupt``,
:class:`~av4ev_cli.errors.Terminated`), so that every ``finally`` runs and the kart gets its stops. Inside a
:data:`held` block it keeps the exception instead and raises it when the outermost block ends. A run's log is
written by the Foxglove SDK, which calls back into Python to write its bytes (:class:`~av4ev_cli.log.log_file.
LogFile`): an exception raised in that callback fails the write, and the SDK then refuses every later write, the
closing summary included (the log was left unfinished, exit 1 instead of 143). Only the main thread's blocks
count: the signal handlers run there.
"""

from __future__ import annotations

import threading
from types import TracebackType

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
