"""The log lines of the libraries under the links (python-can, cantools): taken while a call runs, never printed.

python-can and cantools report some things only through :mod:`logging` (a TRC line python-can cannot
parse, a DBC with two messages on one ID, an slcan adapter that answers oddly). Unconfigured, Python
prints such a record on stderr as a bare line, in the middle of the command's own output. Inside
:func:`captured` the library's records go to ``on_record`` (to be counted or turned into the command's
own one-line message) and nowhere else.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator

LIBRARIES = ("can", "cantools")


@contextlib.contextmanager
def captured(on_record: Callable[[logging.LogRecord], None] | None = None,
             names: tuple[str, ...] = LIBRARIES) -> Iterator[None]:
    """Inside the block, the records of the loggers ``names`` (and their children) go to ``on_record`` only."""

    class Handler(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if on_record is not None:
                on_record(record)

    handler = Handler()
    loggers = [logging.getLogger(n) for n in names]
    kept = [lg.propagate for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.propagate = False
    try:
        yield
    finally:
        for lg, propagate in zip(loggers, kept, strict=True):
            lg.removeHandler(handler)
            lg.propagate = propagate
