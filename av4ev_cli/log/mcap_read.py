"""The one MCAP reader: open a log, its summary, a record-by-record scan that stops at a torn
tail, the message decoders, and indexed message reading.

Every reader of the project (``log info``, the JSON reader of :mod:`.mcap_log`, camera frames in
:mod:`.images`, GNSS fixes in :mod:`av4ev_cli.gnss.sources.bag`, the drive's replay in
:mod:`av4ev_cli.drive.replay`) goes through here, so a log is
opened, checked and cut short the same way everywhere:

* :func:`open_log` refuses a missing, unreadable or non-MCAP file with one InputError;
* :func:`summary_of` gives the summary of a cleanly closed file, None for one cut short;
* :class:`Scan` reads records from the start and ends quietly at the damage (``scan.error``);
* :class:`Decoders` decodes protobuf (Foxglove SDK), CDR (ROS 2, through rosbags) and JSON messages;
* :func:`messages` reads through the index when there is one and falls back to a scan;
* :func:`metadata_of` finds a metadata record the same way.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from av4ev_cli.errors import InputError

MAGIC = b"\x89MCAP"
# (schema, channel, message) as mcap's readers yield them; Any: mcap is imported lazily
Triple = tuple[Any, Any, Any]
Accept = Callable[[Any, Any], bool]  # (schema or None, channel) -> read this channel's messages?


def one_line(exc: BaseException) -> str:
    """``Type: first line of the message`` (at most 200 characters), for an error or a note."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip(": ")[:200]


def open_log(path: Path | str, where: str, prefix: str = "",
             not_mcap: str = "not an MCAP file (bad magic)") -> BinaryIO:
    """``path`` opened for reading, checked to start with the MCAP magic.

    InputError(``prefix`` + what is wrong, ``where``): not found, a folder, unreadable, ``not_mcap``.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{prefix}cannot read: file not found", where)
    if not p.is_file():
        raise InputError(f"{prefix}not a regular file", where)
    try:
        f = open(p, "rb")  # noqa: SIM115 - the caller closes it
        head = f.read(8)
    except OSError as exc:
        raise InputError(f"{prefix}cannot read: {exc.strerror or exc}", where) from None
    if not head.startswith(MAGIC):
        f.close()
        raise InputError(prefix + not_mcap, where)
    f.seek(0)
    return f


def summary_of(f: BinaryIO) -> Any:
    """The summary of an MCAP file closed cleanly, None when it has none or it cannot be read."""
    from mcap.reader import make_reader

    try:
        summary = make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - mcap, struct and OS errors for a missing or torn footer
        summary = None
    f.seek(0)
    return summary


@dataclass
class Scan:
    """A log read record by record from the start, to its end or to the first damage.

    ``error`` says why it stopped early (a torn tail after ``kill -9``, a bad chunk), None if it
    read to the end; ``footer`` tells a file closed cleanly. Schemas and channels met are kept.
    """

    f: BinaryIO
    validate_crcs: bool = False
    error: str | None = None
    footer: bool = False
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)

    def records(self) -> Iterator[Any]:
        """Every record in file order (chunks opened); ends quietly at the damage."""
        from mcap.records import Channel, Footer, Schema
        from mcap.stream_reader import StreamReader

        self.f.seek(0)
        it = StreamReader(self.f, skip_magic=False, validate_crcs=self.validate_crcs).records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception as exc:  # noqa: BLE001 - EndOfFile, CRC, decompression, struct errors
                self.error = one_line(exc)
                return
            if isinstance(rec, Schema):
                self.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                self.channels.setdefault(rec.id, rec)
            elif isinstance(rec, Footer):
                self.footer = True
            yield rec

    def messages(self, accept: Accept | None = None) -> Iterator[Triple]:
        """(schema or None, channel, message) in file order for the channels ``accept`` takes."""
        from mcap.records import Message

        taken: dict[int, bool] = {}
        for rec in self.records():
            if not isinstance(rec, Message):
                continue
            ch = self.channels.get(rec.channel_id)
            if ch is None:
                continue
            ok = taken.get(ch.id)
            if ok is None:
                ok = taken[ch.id] = accept is None or accept(self.schemas.get(ch.schema_id), ch)
            if ok:
                yield self.schemas.get(ch.schema_id), ch, rec


class _JsonFactory:
    """JSON messages (``json`` encoding, as the project's JSON channels are)."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


class _CdrFactory:
    """ROS 2 CDR messages, deserialised by rosbags from the channel's ``ros2msg`` or ``ros2idl`` schema (or the
    standard definition of its type, :mod:`av4ev_cli.log.ros2_types`); ``types`` decodes a whole file's types."""

    def __init__(self, types: Any = None) -> None:
        self.types = types

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        if message_encoding != "cdr" or schema is None:
            return None
        from av4ev_cli.log.ros2_types import CdrTypes

        types = self.types if self.types is not None else CdrTypes(cdr_definitions([schema]))
        return types.decoder(schema.name) if types.knows(schema.name) else None


def cdr_definitions(schemas: Iterable[Any]) -> dict[str, tuple[str, str]]:
    """{type: (schema encoding, definition text)} of MCAP schema records, for :class:`~av4ev_cli.log.ros2_types.CdrTypes`."""
    return {sc.name: (sc.encoding, bytes(sc.data).decode("utf-8", "replace")) for sc in schemas if sc is not None}


class Decoders:
    """Decodes messages by their channel's encoding: protobuf, ROS 2 CDR or JSON (one decoder per channel).

    ``cdr_types``: a :class:`~av4ev_cli.log.ros2_types.CdrTypes` of the file's schemas (else one per schema)."""

    def __init__(self, cdr_types: Any = None) -> None:
        from mcap_protobuf.decoder import DecoderFactory as ProtobufFactory

        self._factories: list[Any] = [ProtobufFactory(), _CdrFactory(cdr_types), _JsonFactory()]
        self._by_channel: dict[int, Callable[[bytes], Any]] = {}

    def decoder_for(self, schema: Any, channel: Any) -> Callable[[bytes], Any]:
        """The decoder of ``channel``'s messages; ValueError when no decoder knows its encoding."""
        dec = self._by_channel.get(channel.id)
        if dec is None:
            for factory in self._factories:
                dec = factory.decoder_for(channel.message_encoding, schema)
                if dec is not None:
                    break
            if dec is None:
                raise ValueError(f"no decoder for {channel.message_encoding} messages on {channel.topic}")
            self._by_channel[channel.id] = dec
        return dec

    def decode(self, schema: Any, channel: Any, data: bytes) -> Any:
        """The decoded message; ValueError when no decoder knows the encoding, the decoder's error if bad."""
        return self.decoder_for(schema, channel)(data)


@dataclass
class Tail:
    """How :func:`messages` ended: ``error`` is why it stopped early (None: read to the end);
    ``indexed`` whether the file's summary was used (False: scanned from the start)."""

    error: str | None = None
    indexed: bool = False


def messages(f: BinaryIO, accept: Accept | None = None, topics: Iterable[str] | None = None,
             tail: Tail | None = None, validate_crcs: bool = False) -> Iterator[Triple]:
    """(schema, channel, message) of the channels ``accept`` takes (and ``topics``, if given).

    A file with a summary is read through its index in log-time order; one cut short is scanned
    from the start in file order. Either way damage ends the iteration quietly, with ``tail.error``
    (``validate_crcs``: a chunk whose CRC is wrong is damage too, not garbage passed on).
    """
    from mcap.reader import make_reader

    t = tail if tail is not None else Tail()
    wanted = set(topics) if topics is not None else None

    def take(sc: Any, ch: Any) -> bool:
        return (wanted is None or ch.topic in wanted) and (accept is None or accept(sc, ch))

    summary = summary_of(f)
    if summary is not None:
        t.indexed = True
        chosen = [ch.topic for ch in summary.channels.values() if take(summary.schemas.get(ch.schema_id), ch)]
        if not chosen:
            return
        try:
            yield from make_reader(f, validate_crcs=validate_crcs).iter_messages(topics=chosen, log_time_order=True)
        except Exception as exc:  # noqa: BLE001 - a bad chunk inside an indexed file
            t.error = one_line(exc)
        return
    scan = Scan(f, validate_crcs=validate_crcs)
    yield from scan.messages(take)
    t.error = scan.error


def metadata_of(f: BinaryIO, name: str, tail: Tail | None = None) -> dict[str, str] | None:
    """The key/value map of the first metadata record called ``name``, None if there is none.

    A file with a summary is looked up through its metadata index; one cut short is scanned from
    the start up to the record (metadata come before the data they describe) or to the damage,
    with ``tail.error``.
    """
    from mcap.reader import make_reader
    from mcap.records import Metadata

    t = tail if tail is not None else Tail()
    summary = summary_of(f)
    if summary is not None:
        t.indexed = True
        if not any(ix.name == name for ix in summary.metadata_indexes):
            return None
        try:
            found = next((dict(m.metadata) for m in make_reader(f).iter_metadata() if m.name == name), None)
        except Exception as exc:  # noqa: BLE001 - a bad metadata record inside an indexed file
            t.error = one_line(exc)
            found = None
        f.seek(0)
        return found
    scan = Scan(f)
    for rec in scan.records():
        if isinstance(rec, Metadata) and rec.name == name:
            f.seek(0)
            return dict(rec.metadata)
    t.error = scan.error
    f.seek(0)
    return None
