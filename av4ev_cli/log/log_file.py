"""The file a run's log is written to: what the Foxglove SDK's MCAP writer writes through, and the old log kept
until the new one is whole.

* No file of that name yet: the log is written under its own name. A run cut short (``kill -9``, the power
  lost) leaves it there, readable up to its last flushed chunk.
* An old file (``--force``): the log is written beside it as ``NAME.XXXXXXXX.partial.mcap`` and renamed over
  the old one only once closed whole (fsynced first): :class:`av4ev_cli.files.ReplaceWhenWhole`, the one rule
  for every log written over a run. A run cut short leaves the old file as it was and the cut log under the
  partial name.
* A failed write (disk full, device gone) is not raised into the SDK, which would print a line for every
  later message; it is kept in :attr:`LogFile.error`, the owner checks :meth:`LogFile.check` every tick and
  ends the run in one line (exit 1). What was written up to the failure is kept, and the line says where.
"""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path
from typing import BinaryIO

from av4ev_cli.errors import WorkFailed
from av4ev_cli.files import ReplaceWhenWhole, WriteFailed, default_mode


def _open_fd(fd: int) -> BinaryIO:
    """The open file descriptor as an unbuffered binary file (where the log's bytes go: a test fills it)."""
    return os.fdopen(fd, "r+b", buffering=0)


class LogFile:
    """A binary file with ``write``, ``seek``, ``tell`` and ``flush`` (what ``foxglove.open_mcap`` takes)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            self.place = ReplaceWhenWhole(self.path)
            self.written = self.place.name
            self.replacing = self.place.replacing
            fd = (os.open(self.written, os.O_RDWR) if self.replacing else
                  os.open(self.written, os.O_RDWR | os.O_CREAT | os.O_TRUNC, default_mode()))
        except OSError as exc:
            raise WriteFailed(self.path, exc) from None
        self._file = _open_fd(fd)
        self.error: OSError | None = None
        self._pos = self._size = 0  # where the writer is, how far it has written (bytes)
        self.discarded = False

    # --- what the writer calls --------------------------------------------------------
    def write(self, data: bytes | bytearray) -> int:
        """Write all of ``data``. After a failure nothing more reaches the file, but the position moves on as
        if it had (the writer checks its own positions)."""
        view = memoryview(data)
        while self.error is None and view:
            try:
                n = self._file.write(view)
                if not n:
                    raise OSError(errno.EIO, "the file took no bytes")
                view = view[n:]
            except OSError as exc:
                self.error = exc
        self._pos += len(data)
        self._size = max(self._size, self._pos)
        return len(data)

    def seek(self, offset: int, whence: int = os.SEEK_SET) -> int:
        base = {os.SEEK_SET: 0, os.SEEK_CUR: self._pos, os.SEEK_END: self._size}[whence]
        self._pos = base + offset
        if self.error is None:
            self._file.seek(self._pos)
        return self._pos

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Unbuffered: every write has reached the operating system already."""

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    # --- what the log calls -------------------------------------------------------------
    def check(self) -> None:
        """WorkFailed (one line) once a write has failed."""
        if self.error is None:
            return
        reason = self.error.strerror or str(self.error)
        if self.discarded:
            kept = "nothing was logged" + (f"; the earlier {self.path} was left as it was" if self.replacing else "")
        elif self.replacing:
            kept = (f"the earlier {self.path} was left as it was; the log up to the failure is in {self.written} "
                    "(cut short)")
        else:
            kept = "it holds the log up to the failure (cut short)"
        raise WorkFailed(f"could not write the log {self.path}: {reason}; {kept}")

    def finish(self) -> None:
        """The writer has closed the log: fsync it and put it in place (over the old file, if any)."""
        if self.error is None:
            try:
                os.fsync(self._file.fileno())
            except OSError as exc:
                self.error = exc
        self._file.close()
        self.check()
        self.place.commit()

    def discard(self) -> None:
        """The log could not even start (its header, metadata or attachments): remove what was written."""
        self._file.close()
        self.discarded = True
        with contextlib.suppress(OSError):
            os.unlink(self.written)
