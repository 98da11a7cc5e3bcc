"""The one MCAP logger: JSON channels written as they come, readable by Foxglove and by :func:`read_mcap`.

The writer streams unchunked records and flushes and fsyncs the file at least every ``sync_s``
seconds, so a killed process loses at most the last second; a clean :meth:`McapLog.close` adds
the summary (schemas, channels, statistics). Each topic carries JSON with a JSON Schema
(``jsonschema`` encoding), which Foxglove reads without plugins.

The caller checks the output with :func:`av4ev_cli.files.check_output` before the work; this is
a stream (a log cannot be written by one atomic rename), opened once and appended to.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from av4ev_cli.files import WriteFailed, fsync_dir
from av4ev_cli.jsonsafe import finite_json

SYNC_S = 1.0


@dataclass(frozen=True)
class LoggedMessage:
    """One message read back: topic, log time in ns since the Unix epoch, decoded JSON payload."""

    topic: str
    log_time_ns: int
    payload: dict[str, Any]


class McapLog:
    """An MCAP file being written: ``channel()`` once per topic, then ``write()``; ``close()`` at the end."""

    def __init__(self, path: Path | str, profile: str = "", sync_s: float = SYNC_S) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.sync_s = sync_s
        try:
            self._f: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - a stream kept open until close()
        except OSError as exc:
            raise WriteFailed(self.path, exc) from None
        self._w = Writer(self._f, use_chunking=False)
        self._w.start(profile=profile, library="av4ev")
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._last_sync = time.monotonic()
        self.messages = 0
        self.closed = False

    def channel(self, topic: str, schema_name: str, schema: dict[str, Any] | None = None) -> int:
        """The channel id of ``topic``, registering it (with a JSON Schema) the first time."""
        cid = self._channels.get(topic)
        if cid is None:
            body = json.dumps(schema or {"type": "object"}).encode()
            sid = self._w.register_schema(name=schema_name, encoding="jsonschema", data=body)
            cid = self._w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = cid
            self._seq[cid] = 0
        return cid

    def write(self, topic: str, payload: dict[str, Any], log_time_ns: int | None = None,
              schema_name: str | None = None, schema: dict[str, Any] | None = None) -> None:
        """Append one JSON message (NaN/inf become null); registers the topic on first use."""
        cid = self._channels.get(topic)
        if cid is None:
            cid = self.channel(topic, schema_name or topic.strip("/").replace("/", ".") or "message", schema)
        t = time.time_ns() if log_time_ns is None else int(log_time_ns)
        seq = self._seq[cid]
        self._seq[cid] = seq + 1
        try:
            self._w.add_message(channel_id=cid, log_time=t, publish_time=t, sequence=seq,
                                data=json.dumps(finite_json(payload), separators=(",", ":")).encode())
        except OSError as exc:
            raise WriteFailed(self.path, exc) from None
        self.messages += 1
        self.maybe_sync()

    def maybe_sync(self, force: bool = False) -> None:
        """Flush and fsync when the last sync is ``sync_s`` old (call it on idle ticks too)."""
        now = time.monotonic()
        if self.closed or (not force and now - self._last_sync < self.sync_s):
            return
        try:
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as exc:
            raise WriteFailed(self.path, exc) from None
        self._last_sync = now

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if self.closed:
            return
        try:
            self._w.finish()
            self._f.flush()
            os.fsync(self._f.fileno())
        except OSError as exc:
            raise WriteFailed(self.path, exc) from None
        finally:
            self.closed = True
            self._f.close()
        fsync_dir(self.path.parent if str(self.path.parent) else Path("."))

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class ReadStats:
    """What :func:`read_mcap` met: messages read, messages not JSON, and why it stopped early (if it did)."""

    messages: int = 0
    not_json: int = 0
    truncated: str | None = None


def read_mcap(path: Path | str, topics: tuple[str, ...] | None = None, prefix: str | None = None,
              stats: ReadStats | None = None, where: str | None = None) -> Iterator[LoggedMessage]:
    """The JSON messages of an MCAP file in file order, optionally only ``topics`` or a topic ``prefix``.

    A file cut short (a killed writer) ends the iteration quietly with ``stats.truncated`` set;
    a file that is not MCAP at all raises InputError. Read through :mod:`av4ev_cli.log.mcap_read`.
    """
    from av4ev_cli.log.mcap_read import Scan, open_log

    p = Path(path)
    st = stats if stats is not None else ReadStats()

    def take(_schema: Any, channel: Any) -> bool:
        topic = channel.topic
        return (topics is None or topic in topics) and (prefix is None or topic.startswith(prefix))

    with open_log(p, where or str(p)) as f:
        scan = Scan(f)
        for _, channel, rec in scan.messages(take):
            try:
                payload = json.loads(rec.data)
            except (ValueError, UnicodeDecodeError):
                st.not_json += 1
                continue
            if not isinstance(payload, dict):
                st.not_json += 1
                continue
            st.messages += 1
            yield LoggedMessage(channel.topic, rec.log_time, payload)
        st.truncated = scan.error
