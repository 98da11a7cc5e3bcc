"""The one file layer: every file the tool writes is checked before the work and written atomically.

Rules (docs/cli.md, "Files the tool writes"):

* :func:`check_output` runs *before* any work. It refuses an output that is a folder or not a
  regular file (``/dev/full``), the same file as one of the inputs (resolved paths and
  ``os.path.samefile``, so links count), a file shipped inside the installed package, an existing
  file unless ``force`` (or ``update``, for in-place updates the user asked for by name), and a
  folder that does not exist or cannot be written (probed with a real temporary file).
* :func:`atomic_write_bytes` / :func:`atomic_write_text` write a temporary file in the target's
  folder, fsync it and rename it over the target, so a reader never sees half a file and a failed
  write leaves the old file as it was. A symlink is written through to its target. The new file
  gets the mode an ordinary ``open()`` would give (0666 less the umask); a replaced file keeps its
  mode. A failure (full disk, device gone) raises :class:`WriteFailed` (exit 1) naming the file
  and saying that the old one was kept; no temporary file is left behind.
* :func:`write_together` writes several files so that either all are replaced or none is
  (a recording's track, ``.fixes.csv`` and journal).
* :class:`ReplaceWhenWhole` is for a file written over a whole run (a log): a new file is written in
  place, an existing one is replaced only when the new one is whole.
* :func:`read_input_bytes` / :func:`read_input_text` open an input or fail with one line
  (missing, a folder, not a regular file, unreadable, too large, binary, not UTF-8). Every file
  input goes through them: a FIFO or a device is refused at once (opened without blocking and
  checked with fstat), never read until it ends.

Nothing here knows about the terminal or command-line flags.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import BinaryIO

from av4ev_cli.errors import InputError, WorkFailed

Content = bytes | Callable[[BinaryIO], None]


class OutputExists(InputError):
    """The output exists and replacing it was not asked for (exit 2). The CLI adds the flag to use."""

    def __init__(self, path: Path, where: str | None = None) -> None:
        self.path = Path(path)
        super().__init__("exists; refusing to replace it", where or str(path))


class WriteFailed(WorkFailed):
    """A write failed mid-way (disk full, device gone, permission). The old file, if any, is kept."""

    def __init__(self, path: Path, exc: OSError) -> None:
        self.path = Path(path)
        self.errno = exc.errno
        reason = exc.strerror or str(exc)
        super().__init__(f"could not write {path}: {reason}; the earlier file, if any, was left as it was")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def default_mode() -> int:
    """The permission bits a plain ``open(path, 'w')`` would give a new file (0666 less the umask)."""
    return 0o666 & ~_umask()


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def is_shipped(path: Path) -> bool:
    """True if ``path`` lies inside the installed package (its shipped tracks and calibrations)."""
    try:
        real = Path(os.path.realpath(path))
    except OSError:
        return False
    pkg = _package_dir()
    return real == pkg or pkg in real.parents


def same_file(a: Path | str, b: Path | str) -> bool:
    """True if ``a`` and ``b`` name one file: the same resolved path, or a hard link (os.path.samefile)."""
    try:
        if os.path.realpath(a) == os.path.realpath(b):
            return True
        return os.path.exists(a) and os.path.exists(b) and os.path.samefile(a, b)
    except OSError:
        return False


def probe_folder(folder: Path, where: str) -> None:
    """InputError unless a file can really be created in ``folder`` (exists, is a folder, writable)."""
    if not folder.exists():
        raise InputError(f"folder {folder} does not exist", where)
    if not folder.is_dir():
        raise InputError(f"{folder} is not a folder", where)
    try:
        fd, tmp = tempfile.mkstemp(prefix=".av4ev-probe.", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write in folder {folder}: {exc.strerror or exc}", where) from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def check_output(
    path: Path | str,
    *,
    inputs: Iterable[Path | str | None] = (),
    force: bool = False,
    update: bool = False,
    make_folder: bool = False,
    where: str | None = None,
) -> Path:
    """Check, before any work, that ``path`` may be written; returns it as a Path.

    ``update``: the file is changed in place at the user's request (it must exist, no ``force``
    needed). ``make_folder``: create the output's folder if it is missing (one level only).
    ``where`` names the output in messages (default: the path).
    """
    path = Path(path)
    label = where or str(path)
    if str(path) in ("", "."):
        raise InputError("empty file name", label)
    if path.is_dir():
        raise InputError("is a folder, expected a file name", label)
    if path.exists() and not path.is_file():
        raise InputError("is not a regular file (a device or pipe?), expected a file name", label)
    if is_shipped(path):
        raise InputError("is a file shipped inside the installed package, which is never written", label)
    for inp in inputs:
        if inp is not None and same_file(path, Path(inp)):
            raise InputError(f"is the same file as the input {inp}; choose another output", label)
    if update:
        if not path.is_file():
            raise InputError("file not found, expected an existing file to update", label)
    elif path.exists() and not force:
        raise OutputExists(path, label)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    folder = target.parent if str(target.parent) else Path(".")
    if make_folder and not folder.exists() and folder.parent.is_dir():
        try:
            folder.mkdir()
        except OSError as exc:
            raise InputError(f"cannot create folder {folder}: {exc.strerror or exc}", label) from None
    probe_folder(folder, label)
    return path


def _target(path: Path) -> Path:
    """Where to write: a symlink's target (so the link stays a link), else the path itself."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _write_temp(target: Path, content: Content) -> str:
    """Write ``content`` to a new temporary file beside ``target``; return its name."""
    folder = target.parent if str(target.parent) else Path(".")
    try:
        mode = os.stat(target).st_mode & 0o7777
    except OSError:
        mode = default_mode()
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            if isinstance(content, bytes):
                fh.write(content)
            else:
                content(fh)
            fh.flush()
            os.fsync(fh.fileno())
            os.fchmod(fh.fileno(), mode)
    except BaseException:
        _unlink(tmp)
        raise
    return tmp


def _unlink(name: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(name)


def atomic_write_bytes(path: Path | str, content: Content) -> None:
    """Replace ``path`` with ``content`` (bytes, or a function that writes to a binary file) atomically."""
    write_together([(Path(path), content)])


def atomic_write_text(path: Path | str, text: str) -> None:
    """Replace ``path`` with UTF-8 ``text`` (``\\n`` line ends) atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def write_together(files: Sequence[tuple[Path, Content]]) -> None:
    """Write every ``(path, content)`` so that all are replaced or none is.

    All temporary files are written and fsynced first; only then are they renamed into place.
    A failure before the renames leaves every old file as it was and no temporary file behind.
    """
    temps: list[tuple[str, Path]] = []
    current: Path | None = None
    try:
        for path, content in files:
            current = Path(path)
            target = _target(current)
            temps.append((_write_temp(target, content), target))
        for tmp, target in temps:
            current = target
            os.replace(tmp, target)
    except OSError as exc:
        for tmp, _ in temps:
            _unlink(tmp)
        raise WriteFailed(current or Path("?"), exc) from None
    except BaseException:
        for tmp, _ in temps:
            _unlink(tmp)
        raise
    for folder in {t.parent if str(t.parent) else Path(".") for _, t in temps}:
        fsync_dir(folder)


class ReplaceWhenWhole:
    """A file written over a run (a log) that replaces an existing ``path`` only once it is whole.

    :attr:`name` is where the writer writes: for a new file the path itself (a run killed with -9 leaves
    what it synced there); over an existing file ``NAME.XXXXXXXX.partial.SUFFIX`` beside it (the same suffix
    last, so writers that pick their format by suffix pick the same one; a run cut short leaves it there,
    readable, under a name that says what it is), which :meth:`commit` fsyncs and renames over the path,
    keeping its mode. :meth:`discard` removes the temporary file: the old file stays as it was. The one rule
    for every log written over a run: ``can-monitor --log`` and ``drive``'s MCAP log (:mod:`av4ev_cli.log.log_file`).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self.target = _target(self.path)
        self.replacing = self.target.exists()
        self.name = self.target
        if self.replacing:
            folder = self.target.parent if str(self.target.parent) else Path(".")
            mode = os.stat(self.target).st_mode & 0o7777
            fd, tmp = tempfile.mkstemp(prefix=f"{self.target.stem}.", suffix=f".partial{self.target.suffix}",
                                       dir=folder)
            os.fchmod(fd, mode)
            os.close(fd)
            self.name = Path(tmp)

    def commit(self) -> None:
        """The written file in place (fsynced); WriteFailed if that fails, the old file then kept."""
        try:
            fd = os.open(self.name, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            if self.replacing:
                os.replace(self.name, self.target)
        except OSError as exc:
            self.discard()
            raise WriteFailed(self.path, exc) from None
        fsync_dir(self.target.parent if str(self.target.parent) else Path("."))

    def discard(self) -> None:
        """Remove the temporary file (replacing only): the old file is left as it was."""
        if self.replacing:
            _unlink(str(self.name))


def fsync_dir(folder: Path) -> None:
    """fsync a folder so a file created, renamed or removed in it survives a crash (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --- inputs -------------------------------------------------------------------
DEFAULT_MAX_INPUT_BYTES = 256 * 1024 * 1024


def read_input_bytes(path: Path | str, what: str = "file", max_bytes: int = DEFAULT_MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file, or an InputError of one line naming the file.

    ``what`` says what was expected (``"a YAML file"``, ``"an NMEA log"``). Refused: a missing
    file, a folder, anything but a regular file (a FIFO nobody writes would block the read for ever,
    a device never ends), an unreadable file (permission, I/O error such as ``/proc/self/mem``) and a
    file larger than ``max_bytes`` (read in chunks, so ``/proc`` files whose size is reported as 0
    are capped too).
    """
    path = Path(path)
    where = str(path)
    if path.is_dir():
        raise InputError(f"is a folder, expected {what}", where)
    try:
        with _open_regular(path, what) as fh:
            chunks: list[bytes] = []
            total = 0
            while True:
                chunk = fh.read(min(1 << 20, max_bytes + 1 - total))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
                if total > max_bytes:
                    raise InputError(f"file is larger than the {max_bytes} bytes allowed for {what}", where)
    except FileNotFoundError:
        raise InputError("file not found", where) from None
    except IsADirectoryError:
        raise InputError(f"is a folder, expected {what}", where) from None
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror or exc}", where) from None
    return b"".join(chunks)


def _open_regular(path: Path, what: str) -> BinaryIO:
    """``path`` open for reading, or InputError unless it is a regular file. Opened with O_NONBLOCK, so a
    FIFO without a writer does not block the open; fstat then says what was opened (no race with a
    file swapped in between)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise InputError(f"is a folder, expected {what}", str(path))
        if not stat.S_ISREG(mode):
            kind = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a device" if stat.S_ISCHR(mode) or \
                stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
            raise InputError(f"is {kind}, expected {what} (a regular file)", str(path))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input_text(
    path: Path | str,
    what: str = "a text file",
    max_bytes: int = DEFAULT_MAX_INPUT_BYTES,
    *,
    encoding: str = "utf-8",
    allow_nul: bool = False,
) -> str:
    """The text of an input file (UTF-8, a leading BOM dropped), or a one-line InputError.

    Besides :func:`read_input_bytes`'s refusals: bytes that are not UTF-8, and NUL bytes
    (binary data) unless ``allow_nul``.
    """
    raw = read_input_bytes(path, what, max_bytes)
    where = str(path)
    if not allow_nul and b"\x00" in raw:
        raise InputError(f"binary data (NUL byte), expected {what}", where)
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start}), expected {what}", where) from None
    return text[1:] if text.startswith("\ufeff") else text
