"""An MCAP file as a :class:`~av4ev_cli.log.recording.Recording`: av4ev's drive logs (protobuf and JSON), a
rosbag2 MCAP file (CDR, ``ros2msg`` or ``ros2idl`` schemas), any Foxglove MCAP; read through
:mod:`av4ev_cli.log.mcap_read`.

A file closed cleanly is read through its summary: its topics and counts at once, messages in log-time order.
One cut short (no summary: the recorder was killed) is scanned once from the start for its topics and counts,
up to the damage (:attr:`damage`), and its messages come in file order up to the same point.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from av4ev_cli.log.recording_types import FOXGLOVE, ROS2, Message, Recording, TopicInfo


def _topics(channels: Iterable[Any], schemas: dict[int, Any], counts: dict[int, int] | None) -> dict[str, TopicInfo]:
    out: dict[str, TopicInfo] = {}
    for ch in channels:
        sc = schemas.get(ch.schema_id)
        count = None if counts is None else counts.get(ch.id, 0)
        have = out.get(ch.topic)
        if have is not None and count is not None and have.count is not None:
            count += have.count  # one topic over several channels (a writer restarted): counted together
        out[ch.topic] = TopicInfo(ch.topic, sc.name if sc is not None else "", ch.message_encoding, count)
    return out


@dataclass
class McapRecording(Recording):
    """An open MCAP file; ``file`` is closed by :meth:`close`."""

    file: BinaryIO | None = None
    schemas: dict[int, Any] = field(default_factory=dict)
    span_ns: tuple[int, int] | None = None
    _decoders: Any = None
    _cdr: Any = None

    @classmethod
    def open(cls, path: Path, where: str, prefix: str = "", not_mcap: str = "not an MCAP file (bad magic)") -> McapRecording:
        """InputError (``prefix`` + what, ``where``) when the file cannot be read or is not MCAP."""
        from av4ev_cli.log.mcap_read import Scan, open_log, summary_of

        f = open_log(path, where, prefix, not_mcap)
        rec = cls(path, where, "MCAP", file=f)
        try:
            summary = summary_of(f)
            if summary is not None:
                stats = summary.statistics
                counts = dict(stats.channel_message_counts) if stats is not None else None
                rec.schemas = dict(summary.schemas)
                rec.topics = _topics(summary.channels.values(), rec.schemas, counts)
                if stats is not None and stats.message_count:
                    rec.span_ns = (stats.message_start_time, stats.message_end_time)
            else:
                rec._scan_for_topics(Scan(f))
            rec._open_decoders()
        except BaseException:
            f.close()
            raise
        return rec

    def _scan_for_topics(self, scan: Any) -> None:
        """A file without its summary: one pass for the channels and counts, up to the damage."""
        from mcap.records import Message as McapMessage

        counts: dict[int, int] = {}
        first = last = None
        for rec in scan.records():
            if isinstance(rec, McapMessage):
                counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
                first = rec.log_time if first is None else min(first, rec.log_time)
                last = rec.log_time if last is None else max(last, rec.log_time)
        self.schemas = dict(scan.schemas)
        self.topics = _topics(scan.channels.values(), self.schemas, counts)
        self.damage, self.indexed = scan.error, False
        self.span_ns = (first, last) if first is not None and last is not None else None

    def _open_decoders(self) -> None:
        from av4ev_cli.log.mcap_read import Decoders, cdr_definitions

        cdr = [t for t in self.topics.values() if t.encoding == "cdr"]
        self.family = ROS2 if cdr and len(cdr) == len(self.topics) else FOXGLOVE
        if cdr:
            from av4ev_cli.log.ros2_types import CdrTypes

            wanted = {t.type for t in cdr}
            self._cdr = CdrTypes(cdr_definitions(sc for sc in self.schemas.values() if sc.name in wanted))
        self._decoders = Decoders(self._cdr)

    def knows(self, msgtype: str, encoding: str) -> bool:
        if encoding == "cdr":
            return self._cdr is not None and self._cdr.knows(msgtype)
        return encoding in ("protobuf", "json")

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        """The messages of ``topics``: through the index in log-time order, or scanned in file order (a file cut
        short). Damage ends it quietly with :attr:`damage` set."""
        from av4ev_cli.log.mcap_read import Tail, messages

        assert self.file is not None
        tail = Tail()
        wanted = list(topics)
        if not wanted:
            return
        by_channel: dict[int, Any] = {}
        for schema, channel, msg in messages(self.file, topics=wanted, tail=tail):
            decoder = by_channel.get(channel.id)
            if decoder is None:
                decoder = by_channel[channel.id] = self._decoder(schema, channel)
            yield Message(channel.topic, schema.name if schema is not None else "", msg.log_time, msg.data, decoder)
        if tail.error is not None:
            self.damage = tail.error

    def _decoder(self, schema: Any, channel: Any) -> Any:
        """The channel's decoder; one that raises the reason when no decoder knows its messages."""
        try:
            return self._decoders.decoder_for(schema, channel)
        except ValueError as exc:
            reason = str(exc)

            def refuse(data: Any) -> Any:
                raise ValueError(reason)

            return refuse

    def metadata(self, name: str) -> dict[str, str] | None:
        from av4ev_cli.log.mcap_read import metadata_of

        assert self.file is not None
        return metadata_of(self.file, name)

    def time_span_ns(self) -> tuple[int, int] | None:
        return self.span_ns

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
            self.file = None
