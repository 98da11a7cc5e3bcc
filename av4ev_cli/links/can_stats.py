"""What the CAN monitor counts: frames per ID, rates, jitter, staleness, bus load, error frames.

:meth:`BusStats.on_message` runs once per frame (in python-can's Notifier thread, or in a replay
loop) and only counts: it appends the timestamp and keeps the last frame. Everything else
(decoding the last frame per ID, rates over a sliding window, jitter, bus load) is done in
:meth:`BusStats.snapshot`, a few times per second. Times are the frames' own timestamps, so a
replay gives the rates it had when recorded.

Bus load uses classic CAN bit lengths: 47 + 8n bits for a standard frame (67 + 8n extended)
without stuffing, up to 55 + 10n with worst-case stuffing (:data:`WORST_CASE_BITS`).
"""

from __future__ import annotations

import bisect
import math
import threading
from dataclasses import dataclass, field
from typing import Any

from av4ev_cli.links.dbc import BusSpec

WINDOW_S = 5.0  # sliding window of rates, jitter and bus load
STALE_PERIODS = 3.0
CHECK_TOLERANCE = 0.30
MAX_KEPT = 200_000  # timestamps kept per ID between snapshots (snapshots trim to the window)
EXT_FLAG = 1 << 29  # key of an extended ID: id | EXT_FLAG (never a DBC standard ID)


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Nominal bits of a classic data frame without stuffing (incl. the 3-bit interframe space)."""
    return (67 if extended else 47) + 8 * dlc


def worst_case_bits(dlc: int) -> int:
    """Bits of a standard frame with worst-case bit stuffing."""
    return 55 + 10 * dlc


# SocketCAN error classes in an error frame's ID (linux/can/error.h); python-can follows them.
_ERROR_CLASSES = ((0x40, "bus_off"), (0x20, "ack"), (0x08, "protocol"), (0x10, "transceiver"), (0x01, "tx_timeout"),
                  (0x02, "lost_arbitration"), (0x80, "bus_error"), (0x100, "restarted"))


def error_classes(msg: Any) -> list[str]:
    """The classes an error frame reports (bus_off, error_passive, error_warning, ack, protocol, ...)."""
    fid = int(msg.arbitration_id)
    out = [name for bit, name in _ERROR_CLASSES if fid & bit]
    if fid & 0x04:  # controller problems: data[1] says which
        d = bytes(msg.data)
        ctrl = d[1] if len(d) > 1 else 0
        if ctrl & 0x30:
            out.append("error_passive")
        elif ctrl & 0x0C:
            out.append("error_warning")
        elif ctrl & 0x03:
            out.append("overflow")
        else:
            out.append("controller")
    return out or ["other"]


@dataclass
class _Entry:
    key: int
    frame_id: int
    extended: bool
    dlc: int | None  # the DBC's length, None for unknown IDs
    usual_dlc: int  # the DBC's length, or the first one seen: frames of other lengths go in ``odd``
    times: list[float] = field(default_factory=list)
    odd: list[tuple[float, int]] = field(default_factory=list)  # (t, length) of frames not of usual_dlc
    count: int = 0
    malformed: int = 0
    last: Any = None  # last well-formed frame (or the last frame, for unknown IDs)
    last_bad: Any = None  # last frame with a wrong length


@dataclass
class MessageRow:
    """One row of the table / one entry of ``messages`` in the JSON."""

    id: int
    extended: bool
    name: str | None
    sender: str | None
    count: int
    rate_hz: float
    expected_hz: float | None
    jitter_ms: float | None
    age_s: float | None
    stale: bool
    last: dict[str, Any] | None  # decoded signals of the last well-formed frame
    units: dict[str, str]
    raw: str | None  # hex payload of the last frame, for unknown IDs and malformed frames
    malformed: int

    def as_json(self) -> dict[str, Any]:
        return {"id": self.id, "extended": self.extended, "name": self.name, "sender": self.sender,
                "count": self.count, "rate_hz": _r(self.rate_hz), "expected_hz": self.expected_hz,
                "jitter_ms": _r(self.jitter_ms), "age_s": _r(self.age_s), "stale": self.stale, "last": self.last,
                "raw": self.raw, "malformed": self.malformed}


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(x, nd)


@dataclass
class Snapshot:
    """The monitor's view at one moment."""

    now: float
    elapsed_s: float
    frames: int
    dropped: int
    error_frames: dict[str, int]
    bus_load_pct: float
    bus_load_worst_pct: float
    malformed: int
    rows: list[MessageRow]

    def as_json(self) -> dict[str, Any]:
        return {"frames": self.frames, "dropped": self.dropped, "error_frames": dict(self.error_frames),
                "error_frames_total": sum(self.error_frames.values()), "malformed": self.malformed,
                "bus_load_pct": _r(self.bus_load_pct, 2), "bus_load_worst_pct": _r(self.bus_load_worst_pct, 2),
                "elapsed_s": _r(self.elapsed_s), "messages": [r.as_json() for r in self.rows]}


class BusStats:
    """Counters of one bus. Thread-safe: ``on_message`` from the receiver, ``snapshot`` from the drawer."""

    def __init__(self, dbc: BusSpec, bitrate: int, window_s: float = WINDOW_S, start_time: float | None = None) -> None:
        self.dbc = dbc
        self.bitrate = bitrate
        self.window_s = window_s
        self.start_time = start_time  # None: the first frame's timestamp
        self.dropped = 0
        self.error_frames: dict[str, int] = {}
        self.read_errors: list[str] = []
        self.last_error = ""
        self._errors_in_row = 0
        self._frames_at_error = -1
        self._entries: dict[int, _Entry] = {}
        self._lock = threading.Lock()
        self.last_time: float | None = None
        for fid, spec in dbc.by_id.items():
            self._entries[fid] = _Entry(fid, fid, False, spec.dlc, spec.dlc)

    @property
    def frames(self) -> int:
        """Data frames counted (every ID, malformed ones included)."""
        return sum(e.count for e in self._entries.values())

    @property
    def consecutive_errors(self) -> int:
        """Reception errors since the last good frame (a dead interface keeps failing)."""
        return self._errors_in_row if self.frames == self._frames_at_error else 0

    # --- per frame: count only -------------------------------------------------
    def on_message(self, msg: Any) -> None:
        with self._lock:
            self._count(msg)

    def _count(self, msg: Any) -> None:
        t = msg.timestamp
        if self.start_time is None:
            self.start_time = t
        self.last_time = t
        if msg.is_error_frame:
            for c in error_classes(msg):
                self.error_frames[c] = self.error_frames.get(c, 0) + 1
            return
        key = msg.arbitration_id | EXT_FLAG if msg.is_extended_id else msg.arbitration_id
        e = self._entries.get(key)
        if e is None:
            e = self._entries[key] = _Entry(key, msg.arbitration_id, msg.is_extended_id, None, len(msg.data))
        times = e.times
        times.append(t)
        e.count += 1
        if len(times) > MAX_KEPT:  # nobody took a snapshot for a long while: bound the memory
            self._trim(t)
        n = len(msg.data)
        if n == e.usual_dlc:
            e.last = msg
            return
        e.odd.append((t, n))
        if e.dlc is None:
            e.last = msg
        else:
            e.malformed += 1
            e.last_bad = msg

    def count_many(self, msgs: Any) -> None:
        """Count an iterable of frames under one lock (replays)."""
        with self._lock:
            for m in msgs:
                self._count(m)

    def _trim(self, now: float) -> None:
        cut = now - self.window_s
        for e in self._entries.values():
            if len(e.times) > 2 and e.times[0] < cut:
                j = bisect.bisect_left(e.times, cut)
                del e.times[: max(0, j - 1)]  # keep one before the window for the first interval
            if e.odd and e.odd[0][0] < cut:
                del e.odd[: bisect.bisect_left(e.odd, (cut, -1))]

    def on_error(self, exc: Exception) -> bool:
        """A reception error (an unparseable SLCAN line, a device hiccup): counted as dropped, never raised."""
        with self._lock:
            self.dropped += 1
            frames = self.frames
            self._errors_in_row = self._errors_in_row + 1 if frames == self._frames_at_error else 1
            self._frames_at_error = frames
            self.last_error = f"{type(exc).__name__}: {exc}"
            if len(self.read_errors) < 20:
                self.read_errors.append(self.last_error)
        return True

    # --- a few times per second: everything else ------------------------------------
    def snapshot(self, now: float | None = None) -> Snapshot:
        """The table now (``now`` in the frames' clock; default: the last frame's time)."""
        with self._lock:
            t_now = now if now is not None else (self.last_time if self.last_time is not None else 0.0)
            if self.last_time is not None:
                self._trim(max(t_now, self.last_time))
            start = self.start_time if self.start_time is not None else t_now
            elapsed = max(0.0, t_now - start)
            span = min(self.window_s, elapsed)
            cut = t_now - span
            rows = [self._row(e, t_now, span) for e in self._entries.values()]
            bits = worst = 0
            for e in self._entries.values():
                n = len(e.times) - bisect.bisect_right(e.times, cut)
                bits += n * frame_bits(e.usual_dlc, e.extended)
                worst += n * worst_case_bits(e.usual_dlc)
                for t, dlc in e.odd:
                    if t > cut:
                        bits += 8 * (dlc - e.usual_dlc)
                        worst += 10 * (dlc - e.usual_dlc)
            errors = dict(self.error_frames)
            frames, dropped = self.frames, self.dropped
        rows.sort(key=lambda r: (r.extended, r.id))
        load = 100.0 * bits / (self.bitrate * span) if span > 0 else 0.0
        load_worst = 100.0 * worst / (self.bitrate * span) if span > 0 else 0.0
        return Snapshot(t_now, elapsed, frames, dropped, errors, load, load_worst,
                        sum(r.malformed for r in rows), rows)

    def _row(self, e: _Entry, now: float, span: float) -> MessageRow:
        spec = self.dbc.by_id.get(e.frame_id) if not e.extended else None
        cut = now - span
        ts = e.times
        i = bisect.bisect_right(ts, cut)
        n = len(ts) - i
        # heard for less than the window: frames per elapsed time since the first one
        partial = i == 0 and n >= 2 and now > ts[0]
        rate = (n - 1) / (now - ts[0]) if partial else (n / span if span > 0 else 0.0)
        jitter = None
        if n >= 3:
            win = ts[max(0, i - 1):]
            gaps = [b - a for a, b in zip(win, win[1:], strict=False)]
            mean = sum(gaps) / len(gaps)
            jitter = 1000.0 * math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
        last_t = ts[-1] if ts else None
        age = None if last_t is None else max(0.0, now - last_t)
        expected = spec.expected_hz if spec is not None else None
        stale = bool(expected) and (age is None or age > STALE_PERIODS / expected)  # type: ignore[operator]
        decoded = None
        raw = None
        if spec is not None:
            if e.last is not None:
                decoded = self.dbc.decode(e.frame_id, bytes(e.last.data))
            if e.last_bad is not None:
                raw = bytes(e.last_bad.data).hex()
        elif e.last is not None:
            raw = bytes(e.last.data).hex()
        return MessageRow(e.frame_id, e.extended, spec.name if spec else None, spec.sender if spec else None, e.count,
                          rate, expected, jitter, age, stale, decoded, spec.units if spec else {}, raw, e.malformed)


@dataclass(frozen=True)
class SenderProblem:
    """One DBC message not heard as expected: who sends it, its ID, and one sentence for the user."""

    node: str
    frame_id: int
    text: str


@dataclass
class CheckResult:
    ok: bool
    issues: list[SenderProblem]

    @property
    def problems(self) -> list[str]:
        """One sentence per silent or slow message (``can-monitor --check``'s JSON)."""
        return [p.text for p in self.issues]


def health_check(snap: Snapshot, dbc: BusSpec, tolerance: float = CHECK_TOLERANCE) -> CheckResult:
    """Every node that sends in the DBC heard at its expected rate, within ``tolerance``."""
    by_id = {r.id: r for r in snap.rows if not r.extended}
    issues: list[SenderProblem] = []
    for node, specs in sorted(dbc.senders().items()):
        for spec in specs:
            r = by_id.get(spec.frame_id)
            exp = spec.expected_hz or 0.0
            what = f"{node}: 0x{spec.frame_id:03X} {spec.name}"
            if r is None or r.count == 0:
                text = f"{what} silent (expected {exp:g} Hz)"
            elif r.stale:
                text = f"{what} went silent {r.age_s:.1f} s ago (expected {exp:g} Hz)"
            elif abs(r.rate_hz - exp) > tolerance * exp:
                text = f"{what} at {r.rate_hz:.1f} Hz, expected {exp:g} Hz ±{tolerance:.0%}"
            elif r.malformed:
                text = f"{what} sent {r.malformed} frame(s) with a wrong length (expected {spec.dlc} bytes)"
            else:
                continue
            issues.append(SenderProblem(node, spec.frame_id, text))
    return CheckResult(not issues, issues)
