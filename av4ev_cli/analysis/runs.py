"""A run read into one trace of positions: a ``drive`` log (through :mod:`av4ev_cli.log.mcap_read`) or a GNSS
recording (through the readers of :mod:`av4ev_cli.gnss.sources`: an NMEA capture, a gpsd JSON capture, an
MCAP of NavSatFix/LocationFix such as ``record-waypoints --bag`` reads).

A drive log gives the judged pose of every tick from ``/lap/delta`` with the lap rule's own progress, so its
laps are drive's to the tick; an older log falls back on ``/sim/truth`` (every 5th tick) or ``/ekf/pose``.
A log cut short is read up to the cut (``warning``). Times are seconds (the loop's clock for a log, the
receiver's UTC seconds for a recording); positions local ENU metres of the track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.track import Track

POSE_TOPICS = ("/lap/delta", "/sim/truth", "/ekf/pose")  # in the order of preference
WATCHDOG = "/drive/watchdog"
DAY_S = 86400.0


@dataclass
class RunTrace:
    """One run's positions in time order: ``progress_m`` the lap rule's input as drive computed it (a drive
    log with ``/lap/delta``), else None; ``stops`` the watchdog's stops (t_s, causes)."""

    where: str
    kind: str  # "drive log" or the GNSS source's label
    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    speed_mps: np.ndarray
    progress_m: np.ndarray | None = None
    stops: list[tuple[float, str]] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)
    warning: str | None = None
    seen: str = ""  # what was read, for the message when no lap is found

    @property
    def drive_rule(self) -> bool:
        """True for a drive log: laps from its ticks as drive took them (timed at the tick past the line)."""
        return self.kind == "drive log"


@dataclass(frozen=True)
class Probe:
    """What a source is, before it is read: a drive log (``meta``, its metadata) or a GNSS recording."""

    path: Path
    meta: dict[str, str] | None
    head: bytes

    @property
    def is_drive_log(self) -> bool:
        return self.meta is not None


def probe(path: Path) -> Probe:
    """Look at ``path``: InputError (exit 2) when it is missing, not a file, unreadable or empty."""
    from av4ev_cli.log.mcap_read import MAGIC

    p, where = Path(path), str(path)
    if not p.exists():
        raise InputError("cannot read: file not found", where)
    if p.is_dir():  # a rosbag2 recording (open_recording says what is wrong with a folder that is not one)
        return Probe(p, None, b"")
    if not p.is_file():
        raise InputError("not a regular file, expected a drive log or a GNSS recording", where)
    try:
        with open(p, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", where) from None
    if not head:
        raise InputError("empty file, expected a drive log or a GNSS recording", where)
    return Probe(p, _drive_meta(p) if head.startswith(MAGIC) else None, head)


def read_run(source: Probe, track: Track, topics: dict[str, str] | None = None) -> RunTrace:
    """The run of a probed source; a GNSS recording's fixes are placed by ``track``'s origin; ``topics``
    picks a recording's fix topic (``{"gnss": "/name"}``), as ``record-waypoints --bag --topic`` does."""
    if source.meta is not None:
        return read_drive_log(source.path, source.meta)
    return read_recording(source.path, track, source.head, topics or {})


def _drive_meta(path: Path) -> dict[str, str] | None:
    from av4ev_cli.log.mcap_read import metadata_of, open_log

    with open_log(path, str(path)) as f:
        meta = metadata_of(f, "av4ev")
    return meta if meta is not None and "t0_ns" in meta else None


def logged_track(path: Path) -> Track | None:
    """The track file a drive log carries as its ``track/...`` attachment (the exact track of the run), None
    when it has none or it does not load."""
    from av4ev_cli.config import validate_text
    from av4ev_cli.log.mcap_read import Scan, open_log, summary_of
    from av4ev_cli.track import TrackFile, track_from_file

    with open_log(path, str(path)) as f:
        try:
            if summary_of(f) is not None:
                from mcap.reader import make_reader

                found = [(a.name, a.data) for a in make_reader(f).iter_attachments()]
            else:
                found = [(r.name, r.data) for r in Scan(f).records() if type(r).__name__ == "Attachment"]
        except Exception:  # noqa: BLE001 - a damaged attachment: use the track's name instead
            return None
    for name, data in found:
        if name.startswith("track/"):
            try:
                return track_from_file(validate_text(TrackFile, data.decode(), f"{path} attachment {name}"))
            except (InputError, UnicodeDecodeError):
                return None
    return None


def _cut_warning(where: str, error: str, end_s: float) -> str:
    return f"{where}: the log is cut short ({error}); analysing its first {end_s:.1f} s, up to the cut"


def read_drive_log(path: Path, meta: dict[str, str]) -> RunTrace:
    """The judged poses of a drive log (``/lap/delta``; older logs ``/sim/truth`` or ``/ekf/pose``), its stops."""
    from av4ev_cli.log.mcap_read import Decoders, Tail, messages, one_line, open_log

    where, t0 = str(path), int(meta["t0_ns"])
    rows: dict[str, list[tuple[float, ...]]] = {t: [] for t in POSE_TOPICS}
    stops: list[tuple[float, str]] = []
    tail, dec = Tail(), Decoders()
    with open_log(path, where) as f:
        try:
            for schema, ch, msg in messages(f, topics=(*POSE_TOPICS, WATCHDOG), tail=tail):
                _take(ch.topic, dec.decode(schema, ch, msg.data), (msg.log_time - t0) / 1e9, rows, stops)
        except Exception as exc:  # noqa: BLE001 - protobuf, JSON and key errors of a bad message
            raise InputError(f"cannot read the log: {one_line(exc)}", where) from None
    topic = next((t for t in POSE_TOPICS if rows[t]), None)
    if topic is None:
        cut = f", cut short ({tail.error})" if tail.error else ""
        raise InputError(f"the log has no poses (no /lap/delta, /sim/truth or /ekf/pose messages{cut})", where)
    a = np.array(sorted(rows[topic]), dtype=float)
    warning = _cut_warning(where, tail.error, float(a[-1, 0])) if tail.error else None
    return RunTrace(where, "drive log", a[:, 0], a[:, 1], a[:, 2], a[:, 3],
                    a[:, 4] if topic == "/lap/delta" else None, stops, meta, warning,
                    f"{len(a)} poses on {topic}")


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _take(topic: str, d: Any, log_s: float, rows: dict[str, list[tuple[float, ...]]],
          stops: list[tuple[float, str]]) -> None:
    """One message into ``rows`` (t, x, y, speed, progress) or ``stops``."""
    if topic == WATCHDOG:
        if d.get("event") == "stop":
            stops.append((_num(d.get("t_s")), ", ".join(str(c) for c in d.get("causes") or [])))
    elif topic == "/ekf/pose":
        p = d.pose.position
        rows[topic].append((log_s, p.x, p.y, math.nan, math.nan))
    else:
        rows[topic].append((_num(d.get("t_s")), _num(d.get("x_m")), _num(d.get("y_m")), _num(d.get("speed_mps")),
                            _num(d.get("progress_m"))))


SQLITE_MAGIC = b"SQLite format 3\x00"  # a rosbag2 recording's .db3 file


def _source(path: Path, head: bytes, topics: dict[str, str]) -> Any:
    """The GNSS source of a recording: a rosbag2 folder, .db3 or MCAP through the one recording reader,
    a gpsd JSON capture, else an NMEA capture."""
    from av4ev_cli.gnss import sources

    if path.is_dir() or head.startswith((b"\x89MCAP", SQLITE_MAGIC)):
        return sources.bag(path, topics=topics)
    if topics:
        raise InputError("--topic picks a topic of a recording (MCAP or rosbag2), not of an NMEA or gpsd capture",
                         str(path))
    if head.lstrip().startswith(b"{"):
        return sources.gpsd_capture(path)
    return sources.nmea_file(path)


def read_recording(path: Path, track: Track, head: bytes, topics: dict[str, str] | None = None) -> RunTrace:
    """The fixes of a GNSS recording, placed on ``track`` (its origin); fixes without a position dropped."""
    from av4ev_cli.geo import Projection, geodetic_to_local
    from av4ev_cli.gnss.fix import Fix, FixQuality
    from av4ev_cli.gnss.sources import SourceEvent

    origin = track.require_origin(f"placing the fixes of {path}")
    src = _source(path, head, topics or {})
    rows, n_fix, notes = [], 0, []
    try:
        for item in src:
            if isinstance(item, Fix):
                n_fix += 1
                if item.quality > FixQuality.NONE and None not in (item.time_s, item.lat_deg, item.lon_deg):
                    rows.append((item.time_s, item.lat_deg, item.lon_deg,
                                 math.nan if item.speed_mps is None else item.speed_mps))
            elif isinstance(item, SourceEvent):
                notes.append(item.message)
    finally:
        src.close()
    seen = f"{n_fix} fixes, {len(rows)} with a position"
    if n_fix == 0:
        raise InputError("no GNSS fixes: expected a drive log, an NMEA capture, a gpsd JSON capture or an MCAP "
                         "of NavSatFix/LocationFix", str(path))
    if not rows:
        raise WorkFailed(f"{path}: no lap: no fix with a position ({seen})")
    a = np.array(rows, dtype=float)
    t = _monotonic(a[:, 0])
    order = np.argsort(t, kind="stable")
    a, t = a[order], t[order]
    x, y, _ = geodetic_to_local(a[:, 1], a[:, 2], origin.height_m, origin, cast(Projection, track.projection))
    speed = a[:, 3]
    if not np.isfinite(speed).any():
        speed = _speed_from_positions(t, x, y)
    warning = next((f"{path}: {n}" for n in notes if "stopped early" in n or "cut short" in n), None)
    return RunTrace(str(path), src.label, t, x, y, speed, None, [], {}, warning, seen)


def _monotonic(t_s: np.ndarray) -> np.ndarray:
    """NMEA times (seconds since midnight) unwrapped over midnight."""
    t = np.asarray(t_s, dtype=float).copy()
    back = np.concatenate([[False], np.diff(t) < -DAY_S / 2])
    return t + DAY_S * np.cumsum(back)


def _speed_from_positions(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """Speed (m/s) from successive positions (central differences); NaN for a single fix."""
    if len(t_s) < 2:
        return np.full(len(t_s), math.nan)
    dt = np.maximum(np.gradient(t_s), 1e-6)
    return np.hypot(np.gradient(x_m), np.gradient(y_m)) / dt
