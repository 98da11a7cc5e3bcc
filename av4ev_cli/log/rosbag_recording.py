"""A rosbag2 recording as a :class:`~av4ev_cli.log.recording.Recording`, read with rosbags (no ROS install):
a folder with ``metadata.yaml`` and its SQLite ``.db3`` or MCAP files (any rosbag2 version rosbags reads, split
bags, zstd file or message compression), or a bare ``.db3`` file.

Messages are CDR; each type is decoded by the recording's own definition when it carries one (rosbag2 from
Iron on), else by the standard one (:mod:`av4ev_cli.log.ros2_types`). A recording that cannot be read is one
InputError: a folder without ``metadata.yaml``, a metadata file rosbags refuses, a missing or damaged
``.db3`` (a copy cut short is caught by its SQLite header before anything is read).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.log.recording_types import ROS2, Message, Recording, TopicInfo

SQLITE_MAGIC = b"SQLite format 3\x00"
NO_METADATA = ("not a rosbag2 recording: the folder has no metadata.yaml (a rosbag2 folder holds metadata.yaml "
               "beside its .db3 or .mcap files)")


def _one_line(exc: BaseException) -> str:
    from av4ev_cli.log.mcap_read import one_line

    return one_line(exc)


def check_db3(path: Path) -> str | None:
    """Why the SQLite file at ``path`` cannot be whole, None when its header agrees with its size.

    The header (SQLite's file format, section 1.3) holds the page size (offset 16) and, when valid (offset 92
    equals the change counter at 24), the database's size in pages (offset 28): a file shorter than that was
    cut short.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(100)
            size = f.seek(0, 2)
    except OSError as exc:
        return f"cannot read {path.name}: {exc.strerror or exc}"
    if len(head) < 100 or not head.startswith(SQLITE_MAGIC):
        return f"{path.name} is not an SQLite database" + (" (empty)" if size == 0 else "")
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    pages = int.from_bytes(head[28:32], "big")
    valid = head[24:28] == head[92:96]
    if valid and pages and size < pages * page:
        return f"{path.name} is cut short ({size} of its {pages * page} bytes)"
    return None


def _definitions(reader: Any) -> dict[str, tuple[str, str]]:
    from rosbags.interfaces import MessageDefinitionFormat

    out: dict[str, tuple[str, str]] = {}
    for conn in reader.connections:
        fmt = conn.msgdef.format
        text = conn.msgdef.data if fmt != MessageDefinitionFormat.NONE else ""
        encoding = "ros2idl" if fmt == MessageDefinitionFormat.IDL else "ros2msg"
        if conn.msgtype not in out or text:
            out[conn.msgtype] = (encoding, text)
    return out


@dataclass
class RosbagRecording(Recording):
    """An open rosbag2 recording (rosbags' Reader); closed by :meth:`close`."""

    reader: Any = None
    types: Any = None

    @classmethod
    def open(cls, path: Path, where: str, prefix: str = "") -> RosbagRecording:
        """InputError (``prefix`` + what, ``where``) when it is no readable rosbag2 recording."""
        if path.is_dir() and not (path / "metadata.yaml").is_file():
            raise InputError(prefix + NO_METADATA, where)
        storage = _storage_of(path, prefix, where) if path.is_dir() else "sqlite3"
        for db3 in ([path] if path.is_file() else sorted(path.glob("*.db3"))):
            why = check_db3(db3)
            if why is not None:
                raise InputError(f"{prefix}not a readable rosbag2 recording: {why}", where)
        from rosbags.rosbag2 import Reader

        try:
            reader = Reader(path)
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags, YAML, SQLite (apsw) and OS errors
            raise InputError(f"{prefix}not a readable rosbag2 recording ({_one_line(exc)})", where) from None
        rec = cls(path, where, family=ROS2, reader=reader)
        try:
            rec.format = f"rosbag2 ({storage})"
            rec.topics = {name: TopicInfo(name, info.msgtype or "", "cdr", info.msgcount)
                          for name, info in reader.topics.items()}
            from av4ev_cli.log.ros2_types import CdrTypes

            rec.types = CdrTypes(_definitions(reader))
        except BaseException:
            reader.close()
            raise
        return rec

    def knows(self, msgtype: str, encoding: str) -> bool:
        return encoding == "cdr" and self.types.knows(msgtype)

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        """The messages of ``topics`` in log-time order; InputError if the storage fails part way (damaged)."""
        wanted = set(topics)
        conns = [c for c in self.reader.connections if c.topic in wanted]
        if not conns:
            return
        decoders: dict[str, Any] = {}
        for conn in conns:
            if conn.msgtype not in decoders and self.types.knows(conn.msgtype):
                decoders[conn.msgtype] = self.types.decoder(conn.msgtype)
        try:
            for conn, log_time_ns, data in self.reader.messages(connections=conns):
                yield Message(conn.topic, conn.msgtype, log_time_ns, data, decoders.get(conn.msgtype, _unknown))
        except Exception as exc:  # noqa: BLE001 - SQLite (apsw), zstd and MCAP errors of a damaged file
            raise InputError(f"the recording is damaged ({_one_line(exc)})", self.where) from None

    def time_span_ns(self) -> tuple[int, int] | None:
        if not self.reader.message_count:
            return None
        return int(self.reader.start_time), int(self.reader.end_time) - 1

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
            self.reader = None


def _unknown(data: Any) -> Any:
    raise ValueError("no definition of this type")


def _storage_of(folder: Path, prefix: str, where: str) -> str:
    """The storage plugin a folder's metadata.yaml names, read with the project's YAML reader first (no
    anchors or aliases, one line if it is not YAML) before rosbags reads it."""
    from av4ev_cli.config import read_yaml

    try:
        meta = read_yaml(folder / "metadata.yaml")
    except InputError as exc:
        raise InputError(f"{prefix}not a readable rosbag2 recording: metadata.yaml: {exc.detail}", where) from None
    info = meta.get("rosbag2_bagfile_information") if isinstance(meta, dict) else None
    storage = info.get("storage_identifier") if isinstance(info, dict) else None
    if not isinstance(storage, str):
        raise InputError(f"{prefix}not a readable rosbag2 recording: metadata.yaml has no "
                         "rosbag2_bagfile_information.storage_identifier", where)
    return storage
