"""A recording's GNSS fixes: a rosbag2 recording (a folder with ``metadata.yaml``, SQLite ``.db3`` or MCAP) or an
MCAP file (a ROS 2 bag, av4ev drive's log, any Foxglove MCAP), read through the one reader interface
(:mod:`av4ev_cli.log.recording`).

The ``gnss`` role: ``sensor_msgs/msg/NavSatFix`` (CDR; ``status`` mapped to the fix quality) on ``/navsatfix``
(the original AV4EV stack's topic), or ``foxglove.LocationFix`` (protobuf as ``av4ev drive`` writes it with the
Foxglove SDK, JSON, or CDR) on ``/gnss/fix``; the only such topic when neither name is there. The ``heading``
role (optional): the Septentrio driver's ``AttEuler`` on ``/atteuler``, passed on as a :class:`Heading` per
valid attitude. ``--topic ROLE=/name`` picks others.

Both fix types define ``altitude`` as metres above the WGS84 ellipsoid, the project's datum. A covariance of
type "approximated" gives a sigma marked as an estimate; "diagonal known" and "known" the receiver's own."""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import SIGMA_ESTIMATE, SIGMA_RECEIVER, Fix, quality_from_navsatfix, quality_from_sigma
from av4ev_cli.gnss.heading import Heading
from av4ev_cli.gnss.sources.base import Item, Source, SourceEvent, finite_or_none, paced

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
COVARIANCE_APPROXIMATED = 1  # position_covariance_type: 0 unknown, 1 approximated, 2 diagonal known, 3 known
LOCATIONFIX = ("foxglove.LocationFix", "foxglove_msgs/msg/LocationFix")
ATT_EULER = "septentrio_gnss_driver/msg/AttEuler"
ATT_EULER_KIND = "AttEuler"  # Heading.kind of a heading from a recording's attitude
ROLES = ("gnss", "heading")  # what --bag reads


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


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _from_cdr_navsatfix(msg: Any, log_time_ns: int) -> Fix:
    """A NavSatFix as rosbags decodes it (the hot path of a long recording): its fields read directly."""
    st = msg.header.stamp
    t = st.sec + st.nanosec * 1e-9 if st.sec or st.nanosec else log_time_ns * 1e-9
    cov_type = int(msg.position_covariance_type)
    sigma = _sigma_from_cov(msg.position_covariance, cov_type)
    utc = dt.datetime.fromtimestamp(t, dt.UTC).isoformat().replace("+00:00", "Z")
    return Fix(time_s=t, lat_deg=_finite(float(msg.latitude)), lon_deg=_finite(float(msg.longitude)),
               alt_m=_finite(float(msg.altitude)), quality=quality_from_navsatfix(int(msg.status.status), sigma),
               sigma_m=sigma, utc=utc, sigma_source=None if sigma is None else SIGMA_ESTIMATE
               if cov_type == COVARIANCE_APPROXIMATED else SIGMA_RECEIVER)


def fix_from_message(schema: str, msg: Any, log_time_ns: int) -> Fix:
    """A decoded NavSatFix or LocationFix (object or JSON dict) -> Fix."""
    if schema == NAVSATFIX and hasattr(msg, "header") and hasattr(msg.header, "stamp"):
        return _from_cdr_navsatfix(msg, log_time_ns)
    t = _stamp(msg, log_time_ns)
    cov_type = _get(msg, "position_covariance_type", 0)
    sigma = _sigma_from_cov(_get(msg, "position_covariance"), cov_type)
    if schema == NAVSATFIX:
        status = _get(_get(msg, "status"), "status", -1)
        quality = quality_from_navsatfix(int(status) if isinstance(status, int) else -1, sigma)
    else:  # LocationFix has no fix type: judge by the covariance
        quality = quality_from_sigma(sigma)
    utc = dt.datetime.fromtimestamp(t, dt.UTC).isoformat().replace("+00:00", "Z")
    return Fix(time_s=t, lat_deg=finite_or_none(_get(msg, "latitude")), lon_deg=finite_or_none(_get(msg, "longitude")),
               alt_m=finite_or_none(_get(msg, "altitude")), quality=quality, sigma_m=sigma, utc=utc,
               sigma_source=None if sigma is None else SIGMA_ESTIMATE if cov_type == COVARIANCE_APPROXIMATED
               else SIGMA_RECEIVER)


def heading_from_atteuler(msg: Any) -> Heading | None:
    """The heading (deg clockwise from true north) of an ``AttEuler``; None without one (an error, mode 0 "no
    attitude", or the receiver's do-not-use value)."""
    heading = float(msg.heading)
    if msg.error or not msg.mode or not math.isfinite(heading) or not 0.0 <= heading <= 360.0:
        return None
    return Heading(heading % 360.0, ATT_EULER_KIND)


@dataclass
class BagCounts:
    """What ``--bag`` read, for the summary: the topics of its roles, the recording's format, headings passed on
    and refused, messages that did not decode."""

    format: str
    topics: dict[str, str] = field(default_factory=dict)
    headings: int = 0
    headings_invalid: int = 0
    undecodable: int = 0


def _topics(rec: Any, topics: dict[str, str], path: Path) -> dict[str, str]:
    """{role: topic} of ``gnss`` (required) and ``heading`` (if the recording has one)."""
    from av4ev_cli.log.recording import choose

    if not rec.topics:
        damage = rec.damage
        why = f"damaged before its first message: {damage}" if damage else "no messages"
        raise InputError(f"{path} is not a readable MCAP file ({why})" if rec.format == "MCAP" or damage
                         else f"{path} has no messages", "bag")
    gnss = choose(rec, "gnss", topics)
    assert gnss is not None  # required: choose raised otherwise
    out = {"gnss": gnss.name}
    heading = choose(rec, "heading", topics, required=False)
    if heading is not None:
        out["heading"] = heading.name
    return out


def _items(rec: Any, chosen: dict[str, str], counts: BagCounts) -> Iterator[Item]:
    """Fix and Heading items in log-time order, notes for what could not be read."""
    messages: Any = rec.messages(chosen.values())
    if not rec.indexed:  # an MCAP cut short comes in file order: put it in log-time order
        yield SourceEvent("note", "MCAP file has no index (cut short?): read from the start" + (
            f" up to the damage ({rec.damage})" if rec.damage else ""))
        messages = sorted(messages, key=lambda m: m.log_time_ns)
    heading_topic = chosen.get("heading")
    for m in messages:
        try:
            obj = m.decode()
        except Exception:  # noqa: BLE001 - protobuf/CDR/JSON decoders raise their own errors
            counts.undecodable += 1
            yield SourceEvent("note", f"undecodable message on {m.topic} at {m.log_time_ns} ns")
            continue
        if m.topic == heading_topic:
            heading = heading_from_atteuler(obj)
            counts.headings += heading is not None
            counts.headings_invalid += heading is None
            if heading is not None:
                yield heading
            continue
        yield fix_from_message(m.type, obj, m.log_time_ns)
    if rec.indexed and rec.damage:
        yield SourceEvent("note", f"bag read stopped early: {rec.damage}")


def bag(path: Path, topic: str | None = None, realtime: bool = False, topics: dict[str, str] | None = None) -> Source:
    """The GNSS fixes (and headings) of a recording, in log-time order; ``topic`` is ``topics={"gnss": topic}``.

    InputError (``bag``, or ``topic`` when a topic is missing, of the wrong type or must be chosen) before
    any item. ``Source.counts`` is a :class:`BagCounts`.
    """
    from av4ev_cli.log.recording import open_recording

    path = Path(path)
    asked = dict(topics or {})
    if topic is not None:
        asked["gnss"] = topic
    rec = open_recording(path, "bag", prefix=f"{path}: ", not_mcap="not a readable MCAP file (bad magic)")
    try:
        chosen = _topics(rec, asked, path)
    except BaseException:
        rec.close()
        raise
    counts = BagCounts(rec.format, chosen)

    def gen() -> Iterator[Item]:
        with rec:
            yield from _items(rec, chosen, counts)

    label = f"bag {path}" + (f" topic {asked['gnss']}" if "gnss" in asked else "")
    return Source(label, paced(gen(), realtime), counts=counts)
