"""``av4ev log info``: what an MCAP log holds -- channels, schemas, counts, duration, metadata,
attachments -- and whether it was closed cleanly. A file cut short (``kill -9``) is read record by
record to its last complete chunk and reported as recovered.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError


def log_info(path: Path) -> dict[str, Any]:
    """The summary of the MCAP file at ``path`` (InputError if it is not MCAP)."""
    from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    where = str(path)
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", where) from None
    with f:
        if not f.read(8).startswith(b"\x89MCAP"):
            raise InputError("not an MCAP file (bad magic)", where)
        f.seek(0)
        schemas: dict[int, tuple[str, str]] = {}
        channels: dict[int, dict[str, Any]] = {}
        counts: Counter[int] = Counter()
        t_min = t_max = None
        metadata: dict[str, dict[str, str]] = {}
        attachments: list[dict[str, Any]] = []
        complete = False
        error = None
        try:
            for rec in StreamReader(f, skip_magic=False, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = (rec.name, rec.encoding)
                elif isinstance(rec, Channel):
                    channels.setdefault(rec.id, {"topic": rec.topic, "message_encoding": rec.message_encoding,
                                                 "schema": schemas.get(rec.schema_id, ("", ""))[0]})
                elif isinstance(rec, Message):
                    counts[rec.channel_id] += 1
                    t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
                    t_max = rec.log_time if t_max is None else max(t_max, rec.log_time)
                elif isinstance(rec, Metadata):
                    metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Attachment):
                    attachments.append({"name": rec.name, "media_type": rec.media_type, "bytes": len(rec.data)})
                elif isinstance(rec, Footer):
                    complete = True
        except Exception as exc:  # a torn tail: EndOfFile, CRC, decompression, struct errors
            error = f"{type(exc).__name__}: {exc}".strip(": ")
    rows = [{**ch, "messages": counts.get(cid, 0)} for cid, ch in sorted(channels.items())]
    return {
        "path": where,
        "complete": complete and error is None,
        "recovered": not complete or error is not None,
        "error": error,
        "messages": int(sum(counts.values())),
        "duration_s": round((t_max - t_min) / 1e9, 3) if t_min is not None and t_max is not None else 0.0,
        "start_time_ns": t_min,
        "channels": rows,
        "metadata": metadata,
        "attachments": attachments,
    }
