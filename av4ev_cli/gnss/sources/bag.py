"""A ROS 2 / Foxglove MCAP bag: ``sensor_msgs/msg/NavSatFix`` (CDR) or ``foxglove.LocationFix`` (protobuf as
``av4ev drive`` writes it with the Foxglove SDK, JSON, or CDR), read through :mod:`av4ev_cli.log.mcap_read`.

Both define ``altitude`` as metres above the WGS84 ellipsoid, the project's datum. A covariance of type
"approximated" gives a sigma marked as an estimate; "diagonal known" and "known" the receiver's own."""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import SIGMA_ESTIMATE, SIGMA_RECEIVER, Fix, quality_from_navsatfix, quality_from_sigma
from av4ev_cli.gnss.sources.base import Item, Source, SourceEvent, finite_or_none, paced

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
COVARIANCE_APPROXIMATED = 1  # position_covariance_type: 0 unknown, 1 approximated, 2 diagonal known, 3 known
LOCATIONFIX = ("foxglove.LocationFix", "foxglove_msgs/msg/LocationFix")


def _sigma_from_cov(cov: Any, cov_type: Any) -> float | None:
    try:
        if int(cov_type) == 0:
            return None
        var = float(cov[0]) + float(cov[4])
    except (TypeError, ValueError, IndexError):
        return None
    return math.sqrt(var) if math.isfinite(var) and var >= 0 else None


def _get(obj: Any, key: str, default: Any = None) -> Any:
    return obj.get(key, default) if isinstance(obj, dict) else getattr(obj, key, default)


def _stamp(obj: Any, log_time_ns: int) -> float:
    st = _get(obj, "header")
    st = _get(st, "stamp") if st is not None else _get(obj, "timestamp")
    sec = _get(st, "sec", _get(st, "seconds"))  # ROS / JSON: sec; protobuf Timestamp: seconds, nanos
    nsec = _get(st, "nanosec", _get(st, "nsec", _get(st, "nanos", 0)))
    if isinstance(sec, (int, float)) and isinstance(nsec, (int, float)) and (sec or nsec):
        return float(sec) + float(nsec) * 1e-9
    return log_time_ns * 1e-9


def fix_from_message(schema: str, msg: Any, log_time_ns: int) -> Fix:
    """A decoded NavSatFix or LocationFix (object or JSON dict) -> Fix."""
    t = _stamp(msg, log_time_ns)
    sigma = _sigma_from_cov(_get(msg, "position_covariance"), _get(msg, "position_covariance_type", 0))
    if schema == NAVSATFIX:
        status = _get(_get(msg, "status"), "status", -1)
        quality = quality_from_navsatfix(int(status) if isinstance(status, int) else -1, sigma)
    else:  # LocationFix has no fix type: judge by the covariance
        quality = quality_from_sigma(sigma)
    utc = dt.datetime.fromtimestamp(t, dt.UTC).isoformat().replace("+00:00", "Z")
    approximated = _get(msg, "position_covariance_type", 0) == COVARIANCE_APPROXIMATED
    return Fix(time_s=t, lat_deg=finite_or_none(_get(msg, "latitude")), lon_deg=finite_or_none(_get(msg, "longitude")),
               alt_m=finite_or_none(_get(msg, "altitude")), quality=quality, sigma_m=sigma, utc=utc,
               sigma_source=None if sigma is None else SIGMA_ESTIMATE if approximated else SIGMA_RECEIVER)


def _usable(ch: Any, sc: Any) -> bool:
    name = sc.name if sc else ""
    return (name == NAVSATFIX and ch.message_encoding == "cdr"
            or name in LOCATIONFIX and ch.message_encoding in ("json", "cdr", "protobuf"))


def _read_index(f: Any, path: Path) -> tuple[dict[str, tuple[Any, Any]], list[tuple[Any, Any, Any]] | None,
                                             str | None]:
    """(channels by topic, messages, note) of an MCAP file.

    An intact file is read through its summary and ``messages`` is None (read lazily later).
    A file without a readable summary (the recorder was killed, the copy was cut short) is
    scanned from the start up to the damage: its GNSS messages come back in log-time order,
    with a note saying how far the scan got.
    """
    from av4ev_cli.log.mcap_read import Scan, summary_of

    summary = summary_of(f)
    if summary is not None:
        return {ch.topic: (ch, summary.schemas.get(ch.schema_id)) for ch in summary.channels.values()}, None, None
    scan = Scan(f)
    messages = list(scan.messages(lambda sc, ch: _usable(ch, sc)))
    channels = {ch.topic: (ch, scan.schemas.get(ch.schema_id)) for ch in scan.channels.values()}
    damage = scan.error
    if not channels:
        why = f"damaged before its first message: {damage}" if damage else "no messages"
        raise InputError(f"{path} is not a readable MCAP file ({why})", "bag")
    messages.sort(key=lambda t: t[2].log_time)
    note = "MCAP file has no index (cut short?): read from the start" + (
        f" up to the damage ({damage})" if damage else "")
    return channels, messages, note


def _choose_topics(channels: dict[str, tuple[Any, Any]], topic: str | None, path: Path) -> list[str]:
    usable = sorted(t for t, (ch, sc) in channels.items() if _usable(ch, sc))
    if topic is not None:
        if topic not in usable:
            raise InputError(f"no NavSatFix/LocationFix topic {topic!r} in {path}; topics: "
                             f"{', '.join(sorted(channels)) or 'none'}", "topic")
        return [topic]
    if not usable:
        raise InputError(f"no {NAVSATFIX} (CDR) or foxglove.LocationFix (protobuf or JSON) channel in {path}",
                         "bag")
    if len(usable) > 1:
        raise InputError(f"{path} has several GNSS topics ({', '.join(usable)}): choose one", "topic")
    return usable


def bag(path: Path, topic: str | None = None, realtime: bool = False) -> Source:
    """NavSatFix (CDR) or LocationFix (protobuf, JSON or CDR) messages of an MCAP file, in log-time order.

    InputError (``bag``, or ``topic`` when the topic is missing or must be chosen) before any item.
    """
    from av4ev_cli.log.mcap_read import Decoders, Tail, open_log
    from av4ev_cli.log.mcap_read import messages as read_messages

    path = Path(path)
    f = open_log(path, "bag", prefix=f"{path}: ", not_mcap="not a readable MCAP file (bad magic)")
    try:
        channels, scanned, note = _read_index(f, path)
        chosen = _choose_topics(channels, topic, path)
        decoders = Decoders()
    except BaseException:
        f.close()
        raise

    def gen() -> Iterator[Item]:
        tail = Tail()
        with f:
            if note is not None:
                yield SourceEvent("note", note)
            if scanned is None:  # through the index, in log-time order; a bad chunk ends it (tail.error)
                messages: Iterator[tuple[Any, Any, Any]] = read_messages(f, topics=chosen, tail=tail)
            else:
                messages = iter([t for t in scanned if t[1].topic in chosen])
            for sc, ch, m in messages:
                try:
                    obj = decoders.decode(sc, ch, m.data)
                except Exception:  # noqa: BLE001 - protobuf/CDR/JSON decoders raise their own errors
                    yield SourceEvent("note", f"undecodable message on {ch.topic} at {m.log_time} ns")
                    continue
                yield fix_from_message(sc.name if sc else "", obj, m.log_time)
            if tail.error:
                yield SourceEvent("note", f"bag read stopped early: {tail.error}")

    return Source(f"bag {path}" + (f" topic {topic}" if topic else ""), paced(gen(), realtime))
