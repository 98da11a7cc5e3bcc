"""``av4ev log info``: what an MCAP log holds -- channels, schemas, counts, duration, metadata,
attachments -- and whether it was closed cleanly. A file cut short (``kill -9``) is read record by
record to its last complete chunk and reported as recovered. A rosbag2 recording (a folder with
``metadata.yaml``, a ``.db3``) is described from its metadata: topics, types, counts, time span.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any


def rosbag_info(path: Path) -> dict[str, Any]:
    """The summary of a rosbag2 recording, in :func:`log_info`'s shape (``format`` says which storage)."""
    from av4ev_cli.log.rosbag_recording import RosbagRecording

    with RosbagRecording.open(path, str(path)) as rec:
        span = rec.time_span_ns()
        rows = [{"topic": t.name, "message_encoding": t.encoding, "schema": t.type, "messages": int(t.count or 0)}
                for t in sorted(rec.topics.values(), key=lambda t: t.name)]
    return {
        "path": str(path),
        "format": rec.format,
        "complete": True,
        "recovered": False,
        "error": None,
        "messages": sum(r["messages"] for r in rows),
        "duration_s": round((span[1] - span[0]) / 1e9, 3) if span else 0.0,
        "start_time_ns": span[0] if span else None,
        "end_time_ns": span[1] if span else None,
        "channels": rows,
        "metadata": {},
        "attachments": [],
    }


def log_info(path: Path) -> dict[str, Any]:
    """The summary of the MCAP file (or rosbag2 recording) at ``path`` (InputError if it is neither)."""
    from av4ev_cli.log.recording import cut_mcap_of, is_rosbag2

    if is_rosbag2(path) and path.exists():
        cut = cut_mcap_of(path)
        if cut is None:
            return rosbag_info(path)
        return {**log_info(cut), "path": str(path), "format": "rosbag2 (mcap, cut short)"}
    from mcap.records import Attachment, Message, Metadata

    from av4ev_cli.log.mcap_read import Scan, open_log

    where = str(path)
    counts: Counter[int] = Counter()
    t_min = t_max = None
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[dict[str, Any]] = []
    with open_log(path, where) as f:
        scan = Scan(f, validate_crcs=True)
        for rec in scan.records():
            if isinstance(rec, Message):
                counts[rec.channel_id] += 1
                t_min = rec.log_time if t_min is None else min(t_min, rec.log_time)
                t_max = rec.log_time if t_max is None else max(t_max, rec.log_time)
            elif isinstance(rec, Metadata):
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                attachments.append({"name": rec.name, "media_type": rec.media_type, "bytes": len(rec.data)})
    channels = {cid: {"topic": ch.topic, "message_encoding": ch.message_encoding,
                      "schema": sc.name if (sc := scan.schemas.get(ch.schema_id)) is not None else ""}
                for cid, ch in scan.channels.items()}
    rows = [{**ch, "messages": counts.get(cid, 0)} for cid, ch in sorted(channels.items())]
    complete = scan.footer and scan.error is None
    return {
        "path": where,
        "format": "MCAP",
        "complete": complete,
        "recovered": not complete,
        "error": scan.error,
        "messages": int(sum(counts.values())),
        "duration_s": round((t_max - t_min) / 1e9, 3) if t_min is not None and t_max is not None else 0.0,
        "start_time_ns": t_min,
        "end_time_ns": t_max,
        "channels": rows,
        "metadata": metadata,
        "attachments": attachments,
    }
