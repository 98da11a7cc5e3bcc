"""Reading recorded CAN logs (``can-monitor --replay``): python-can's readers, made to say what they met.

* **A line or record that cannot be read** is skipped and counted, and the replay goes on past it. The text
  formats (.asc, .log, .trc, .csv) are fed to python-can's reader one line at a time; after a bad line a new
  reader takes over at the next one, given the header's lines again first (so the timestamps keep their
  base). A frame no CAN bus carries is skipped and counted the same way: an ID wider than 29 bits (11 for a
  standard frame), a timestamp that is not a number of seconds from 0 to :data:`MAX_TIMESTAMP_S`.
* **A log cut short** (a killed logger, an interrupted copy) is read up to the cut and says so, with how far
  it was read: a text file whose last line has no end (that line is not read), an .asc without its
  ``End TriggerBlock``, a .blf shorter than its header says, ending inside an object or never closed by its
  logger, an .mcap without its summary. A .blf or .mcap damaged inside is read up to the damage.
* **A file that is not a log** -- empty, or with nothing in it read as a frame or as its format's header
  (``hello world`` saved as .asc) -- is an InputError (exit 2) before the first frame.

python-can's own log lines (its TRC reader logs the lines it cannot parse) are counted, never printed.
"""

from __future__ import annotations

import logging
import re
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, TextIO, cast

from av4ev_cli.errors import InputError

READ_SUFFIXES = (".asc", ".blf", ".log", ".trc", ".csv", ".mcap")
CAN_TOPIC = "/can/"
MAX_TIMESTAMP_S = 1e10  # year 2286: a later (or negative, or not finite) timestamp is no bus time
MAX_EXTENDED_ID, MAX_STANDARD_ID = 0x1FFFFFFF, 0x7FF
TEXT_SUFFIXES = (".asc", ".log", ".trc", ".csv")
_CANDUMP_ID = re.compile(r"^\s*\([^)]*\)\s+\S+\s+([0-9A-Fa-f]*)#")
_HEADER = {  # what the first lines of a log of each text format hold (python-can's readers and writers)
    ".asc": re.compile(r"^\s*(date|base|//|internal events logged|no internal events logged|begin triggerblock)",
                       re.IGNORECASE),
    ".trc": re.compile(r"^\s*;"),
    ".csv": re.compile(r"^\s*timestamp,arbitration_id,", re.IGNORECASE),
}


@dataclass
class ReplayStats:
    """What a replay met: frames read, lines (records) skipped, and why it ended early (cut short, damaged)."""

    frames: int = 0
    stopped: str | None = None  # one sentence: cut short or damaged, and how far the log was read
    skipped: int = 0  # lines or records that could not be read, frames no bus carries
    first_skipped: str | None = None  # where and why, of the first of them
    no_frames: bool = False  # a log (its header is there) with no frame in it
    first_s: float | None = None  # the timestamps of the first and last frame read
    last_s: float | None = None

    def skip(self, where: str, why: str) -> None:
        self.skipped += 1
        if self.first_skipped is None:
            self.first_skipped = f"{where}: {why}"

    @property
    def read_s(self) -> float:
        """Seconds of the log read (from its first frame to its last)."""
        return 0.0 if self.first_s is None or self.last_s is None else max(0.0, self.last_s - self.first_s)

    def ended(self, what: str, why: str) -> None:
        """The log ended early: ``what`` "cut short" or "damaged"."""
        self.stopped = (f"the log is {what} ({why}); replayed its first {self.frames} frames "
                        f"({self.read_s:.1f} s)")

    @property
    def warning(self) -> str | None:
        """One line for the operator, or None when the log was read whole and clean."""
        parts = [self.stopped] if self.stopped else []
        if self.no_frames:
            parts.append("the log holds no frames")
        if self.skipped:
            parts.append(f"{self.skipped} unreadable line(s) or frame(s) skipped (the first: {self.first_skipped})")
        return "; ".join(parts) or None


def one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def check_suffix(path: Path, suffixes: tuple[str, ...], where: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in suffixes:
        raise InputError(f"unknown log format {suffix or '(no suffix)'}; expected one of {', '.join(suffixes)}", where)
    return suffix


def read_log(path: Path | str, stats: ReplayStats | None = None, realtime: bool = False,
             where: str = "replay") -> Iterator[Any]:
    """can.Message objects of a recorded log in file order (paced by their timestamps with ``realtime``).

    InputError before the first frame for a file that is missing, empty or not a log; what the log met on
    the way (lines skipped, a cut) is in ``stats`` (:class:`ReplayStats`) once the iteration ends.
    """
    p = Path(path)
    label = f"{where} {p}"
    suffix = check_suffix(p, READ_SUFFIXES, label)
    if not p.is_file():
        raise InputError("file not found" if not p.exists() else "is not a file", label)
    if p.stat().st_size == 0:
        raise InputError("is empty (0 bytes): not a CAN log", label)
    st = stats if stats is not None else ReplayStats()
    source = _open_source(p, suffix, label, st)
    try:
        yield from _checked(source, st, realtime)
    finally:
        source.close()
    if st.frames == 0 and not source.looks_like_log():
        raise InputError(f"not a CAN log: nothing in it reads as a {suffix} frame or header" +
                         (f" (the first line skipped: {st.first_skipped})" if st.first_skipped else ""), label)
    st.no_frames = st.frames == 0


def _checked(source: _Source, st: ReplayStats, realtime: bool) -> Iterator[Any]:
    """The source's frames that a bus carries (the others skipped and counted), paced with ``realtime``."""
    t0_log = t0_wall = None
    msg = None
    try:
        for msg in source.frames():
            t = msg.timestamp
            if not 0.0 <= t <= MAX_TIMESTAMP_S or (not msg.is_error_frame and msg.arbitration_id > (
                    MAX_EXTENDED_ID if msg.is_extended_id else MAX_STANDARD_ID)):
                st.skip(source.position(), _unfit(msg))
                continue
            if t0_log is None:
                t0_log, t0_wall, st.first_s = t, time.monotonic(), t
            elif realtime:
                delay = (t - t0_log) - (time.monotonic() - t0_wall)  # type: ignore[operator]
                if delay > 0:
                    time.sleep(delay)
            st.frames += 1
            st.last_s = t
            yield msg
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a record that stops the format's reader: the log ends here
        st.ended(*source.damage(exc))
        return
    cut = source.cut()
    if cut is not None:
        st.ended("cut short", cut)


def _unfit(msg: Any) -> str:
    t = msg.timestamp
    if not 0.0 <= t <= MAX_TIMESTAMP_S:
        return f"timestamp {t:g} s, expected 0 to {MAX_TIMESTAMP_S:g} s"
    bits = 29 if msg.is_extended_id else 11
    return f"ID 0x{msg.arbitration_id:X} is wider than {bits} bits"


class _Source:
    """One log's frames as python-can reads them, where the reader is (for messages), and how the log ended."""

    def frames(self) -> Iterator[Any]:
        raise NotImplementedError

    def position(self) -> str:
        raise NotImplementedError

    def damage(self, exc: Exception) -> tuple[str, str]:
        """("cut short" or "damaged", why) for an error that stopped the reader."""
        return "damaged", one_line(exc)

    def cut(self) -> str | None:
        """Why the log looks cut short after it was read to its end, or None."""
        return None

    def looks_like_log(self) -> bool:
        """Whether anything in the file was its format's header (a log with no frames is still a log)."""
        return False

    def close(self) -> None:
        pass


def _open_source(p: Path, suffix: str, label: str, st: ReplayStats) -> _Source:
    if suffix == ".mcap":
        return _McapSource(p, label, st)
    if suffix == ".blf":
        return _BlfSource(p, label)
    return _TextSource(p, suffix, st)


# --- text formats: a line at a time, a new reader after a bad line -------------------------------------------
class _BadLine(Exception):
    """A line the format's reader would misread (a candump ID of more than 8 hex digits)."""


class _Lines:
    """A text log as python-can's readers read it (``for line in file``, ``readline``), one line at a time:
    lines given back to the next reader first (:meth:`again`), the last line held back if it has no end."""

    def __init__(self, fh: TextIO, check: Callable[[str], str | None] | None = None) -> None:
        self._fh, self._check = fh, check
        self._again: deque[str] = deque()
        self.line_no = 0  # lines of the file read so far (not counting lines given again)
        self.unterminated = False
        self.head: list[str] | None = []  # every line handed out before the first frame (None after it)
        self.header_seen = False

    def readline(self, size: int = -1) -> str:
        if self._again:
            line = self._again.popleft()
        else:
            line = self._fh.readline()
            if line and not line.endswith("\n"):
                self.unterminated, line = True, ""  # cut mid-line: that line is not read
            if line:
                self.line_no += 1
                why = self._check(line) if self._check is not None else None
                if why is not None:
                    raise _BadLine(why)
        if self.head is not None and line:
            self.head.append(line)
        return line

    def __iter__(self) -> _Lines:
        return self

    def __next__(self) -> str:
        line = self.readline()
        if not line:
            raise StopIteration
        return line

    def again(self, lines: list[str]) -> None:
        self._again.extend(lines)

    def close(self) -> None:
        """python-can's reader closes its file at the end; the source closes the real one."""


def _candump_check(line: str) -> str | None:
    m = _CANDUMP_ID.match(line)
    if m is not None and len(m.group(1)) > 8:
        return f"ID {m.group(1)} has more than 8 hex digits (29 bits)"
    return None


class _TextSource(_Source):
    def __init__(self, p: Path, suffix: str, st: ReplayStats) -> None:
        import can

        self.suffix, self.st = suffix, st
        self.reader_type: Any = {".asc": can.ASCReader, ".log": can.CanutilsLogReader, ".trc": can.TRCReader,
                                 ".csv": can.CSVReader}[suffix]
        self.path = p
        self._fh = p.open("r", encoding="utf-8", errors="replace", newline=None)
        self.lines = _Lines(self._fh, _candump_check if suffix == ".log" else None)
        self._header: list[str] | None = None
        self._ended_asc = False

    def position(self) -> str:
        return f"line {self.lines.line_no}"

    def frames(self) -> Iterator[Any]:
        with _python_can_logs(self.st, self.position):
            while True:
                read_to = self.lines.line_no
                try:
                    for msg in self.reader_type(self.lines):
                        if self._header is None:
                            self._header = (self.lines.head or [])[:-1]  # the lines before this frame's
                            self.lines.head = None
                        yield msg
                    return
                except Exception as exc:  # noqa: BLE001 - one bad line: skip it, go on with a new reader
                    if self.lines.line_no == read_to and not isinstance(exc, _BadLine):
                        raise  # nothing new was read: the reader cannot go on
                    self.st.skip(self.position(), one_line(exc))
                    self.lines.again(self._restart_lines())

    def _restart_lines(self) -> list[str]:
        if self._header is not None:
            return self._header
        head = (self.lines.head or [])[:-1]  # no frame yet: the lines so far again, without the bad one
        self.lines.head = []
        return head

    def _first_lines(self) -> list[str]:
        return self._header if self._header is not None else (self.lines.head or [])

    def cut(self) -> str | None:
        if self.lines.unterminated:
            return "its last line has no end"
        if self.suffix == ".asc" and self.st.frames and not self._asc_ended():
            return "no End TriggerBlock"
        return None

    def _asc_ended(self) -> bool:
        """Whether the .asc's last line is its ``End TriggerBlock`` (python-can and Vector write one)."""
        with self.path.open("rb") as fh:
            fh.seek(max(0, self.path.stat().st_size - 256))
            return b"end triggerblock" in fh.read().lower()

    def looks_like_log(self) -> bool:
        header = _HEADER.get(self.suffix)
        return header is not None and any(header.match(line) for line in self._first_lines())

    def close(self) -> None:
        self._fh.close()


def _python_can_logs(st: ReplayStats, position: Callable[[], str]) -> Any:
    """python-can's reader logs (a TRC line it cannot parse) counted as skipped lines, never printed."""
    from av4ev_cli.links.library_logs import captured

    def count(record: logging.LogRecord) -> None:
        if record.name == "can.io.trc" and record.levelno >= logging.WARNING:  # "Failed to parse message"
            st.skip(position(), record.getMessage())

    return captured(count, ("can",))


# --- BLF: python-can's reader on a file that notices where it ends ---------------------------------------------
class _Watched:
    """A binary file that notices a read cut short by the end of the file."""

    def __init__(self, fh: BinaryIO, size: int) -> None:
        self._fh, self.size = fh, size
        self.offset = 0
        self.short = False

    def read(self, n: int = -1) -> bytes:
        data = self._fh.read(n)
        self.offset += len(data)
        if n is not None and 0 < len(data) < n:  # b"" at the end of a whole file is no cut
            self.short = True
        return data

    def close(self) -> None:
        """python-can's reader closes its file at the end; the source closes the real one."""


class _BlfSource(_Source):
    def __init__(self, p: Path, label: str) -> None:
        import can

        size = p.stat().st_size
        self._fh = p.open("rb")
        self.file = _Watched(self._fh, size)
        try:
            self.reader = can.BLFReader(cast(BinaryIO, self.file))
        except Exception as exc:  # noqa: BLE001 - BLFParseError, struct.error: not a BLF file at all
            self._fh.close()
            raise InputError(f"not a .blf log (its header does not read: {one_line(exc)})", label) from None
        self.count = 0

    def frames(self) -> Iterator[Any]:
        for msg in self.reader:
            self.count += 1
            yield msg

    def position(self) -> str:
        return f"frame {self.count}"

    def damage(self, exc: Exception) -> tuple[str, str]:
        if self.file.short or self.file.offset >= self.file.size:
            return "cut short", f"it ends inside an object: {one_line(exc)}"
        return "damaged", f"at byte {self.file.offset}: {one_line(exc)}"

    def cut(self) -> str | None:
        header_size = self.reader.file_size
        if header_size > self.file.size:
            return f"{self.file.size} of the {header_size} bytes its header gives"
        if self.file.short:
            return "it ends inside an object"
        if self.reader.object_count == 0 and self.count:
            return "its logger never closed it: killed, or the laptop lost power"
        return None

    def looks_like_log(self) -> bool:
        return True  # its header read

    def close(self) -> None:
        self._fh.close()


# --- MCAP: the JSON frames this tool writes ---------------------------------------------------------------------
class _McapSource(_Source):
    def __init__(self, p: Path, label: str, st: ReplayStats) -> None:
        from av4ev_cli.log.mcap_log import ReadStats

        self.p, self.label, self.st = p, label, st
        self.read = ReadStats()
        self.count = 0

    def frames(self) -> Iterator[Any]:
        import can

        from av4ev_cli.log.mcap_log import read_mcap

        not_json = 0
        for m in read_mcap(self.p, prefix=CAN_TOPIC, stats=self.read, where=self.label):
            for _ in range(self.read.not_json - not_json):
                self.st.skip(self.position(), "a message that is not JSON")
            not_json = self.read.not_json
            d = m.payload
            try:
                data = bytes.fromhex(str(d.get("data", "")))
                msg = can.Message(timestamp=m.log_time_ns / 1e9, arbitration_id=int(d.get("id", 0)),
                                  is_extended_id=bool(d.get("extended", False)),
                                  is_error_frame=bool(d.get("error_frame")), dlc=len(data), data=data, check=False)
            except (TypeError, ValueError) as exc:  # a message this tool did not write
                self.st.skip(f"{self.position()} ({m.topic})", one_line(exc))
                continue
            self.count += 1
            yield msg
        for _ in range(self.read.not_json - not_json):
            self.st.skip(self.position(), "a message that is not JSON")

    def position(self) -> str:
        return f"after frame {self.count}"

    def cut(self) -> str | None:
        why = self.read.truncated
        return "it ends in the middle of a record" if why == "EndOfFile" else why

    def looks_like_log(self) -> bool:
        return True  # read_mcap refuses a file that is not MCAP

