"""Turn a stream of fixes into track points: gate, thin, close the loop, journal to disk.

Frame: local ENU metres about the origin (x east, y north), via :mod:`av4ev_cli.geo`.

Pipeline per fix (:meth:`Recorder.offer`):

1. gates, each counted by reason when it rejects: ``no_fix`` (no position or
   quality NONE), ``below_min_fix``, ``bad_value`` (altitude/time missing or absurd),
   ``out_of_order`` (time not after the last accepted fix), ``jump`` (further from
   the last accepted fix than the top speed allows);
2. an accepted fix is appended to the journal (fsynced at least every
   :data:`SYNC_S` seconds) and kept for the raw CSV;
3. thinning: a point is added every ``spacing_m`` metres (or ``period_s`` seconds)
   while the kart moves faster than ``min_speed_mps``;
4. loop closure (``auto_close``): once the path is ``min_length_m`` long and back
   within ``close_radius_m`` of the first point, the lap ends when the distance to
   the start stops falling: the kart moves away again, stands (slower than
   ``min_speed_mps`` for :data:`CLOSE_STAND_S`), or the source goes quiet
   (:data:`CLOSE_QUIET_S`, see :meth:`Recorder.source_quiet`). The point nearest the
   start ends the lap, and :attr:`Recorder.done` turns true.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.files import fsync_dir, read_input_bytes
from av4ev_cli.geo import Origin, geodetic_to_local
from av4ev_cli.gnss.fix import SIGMA_ESTIMATE, SIGMA_RECEIVER, Fix, FixQuality
from av4ev_cli.gnss.settings import RecorderSettings as RecorderSettings  # also imported from here
from av4ev_cli.polyline import left_normals
from av4ev_cli.track import Track, repeated_points

SYNC_S = 0.25  # journal fsync period (the promise is one second)
JOURNAL_VERSION = 1
JOURNAL_BUFFER_BYTES = 65536  # the journal is also written whenever this much is pending
JUMP_SLACK_M = 1.0  # allowed beyond top speed x dt, plus 3 sigma of both fixes
JUMP_REANCHOR = 5  # this many consecutive, mutually consistent "jumps" mean the earlier fix was wrong
MIN_MOVE_M = 0.01  # period mode: points closer than this are not added
MOVED_M = 3.0  # less path than this while moving is jitter, not a drive ("did not move")
CLOSE_STAND_S = 1.0  # while closing: standing this long (receiver time) ends the lap
CLOSE_QUIET_S = 1.0  # while closing: no fix for this long (wall time) ends the lap
REASONS = ("no_fix", "below_min_fix", "bad_value", "out_of_order", "jump")


@dataclass
class RecorderStats:
    """Counters shown live and in the summary."""

    seen: int = 0
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)
    stationary: int = 0  # accepted fixes not turned into points because the kart stood still
    last: Fix | None = None  # last fix seen (accepted or not)
    speed_mps: float | None = None


def fix_to_record(fix: Fix, rx_unix_s: float | None = None) -> dict[str, Any]:
    """The journal / CSV fields of an accepted fix (``alt``: m above the ellipsoid; ``sigma_src``:
    receiver or estimate)."""
    rec = {"t": fix.time_s, "utc": fix.utc, "lat": fix.lat_deg, "lon": fix.lon_deg, "alt": fix.alt_m,
           "q": fix.quality.label, "sats": fix.sats, "hdop": fix.hdop, "sigma": fix.sigma_m,
           "speed": fix.speed_mps, "course": fix.course_deg}
    if fix.sigma_source is not None:
        rec["sigma_src"] = fix.sigma_source
    if rx_unix_s is not None:
        rec["rx"] = round(rx_unix_s, 3)
    return rec


def fix_from_record(rec: dict[str, Any]) -> Fix:
    """Inverse of :func:`fix_to_record`; ValueError/TypeError/KeyError on a bad record."""
    def num(k: str) -> float | None:
        v = rec.get(k)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError(k)
        return float(v)

    sats = rec.get("sats")
    return Fix(time_s=num("t"), lat_deg=num("lat"), lon_deg=num("lon"), alt_m=num("alt"),
               quality=FixQuality.parse(rec["q"]), sats=int(sats) if isinstance(sats, int) else None,
               hdop=num("hdop"), sigma_m=num("sigma"), speed_mps=num("speed"), course_deg=num("course"),
               utc=rec.get("utc") if isinstance(rec.get("utc"), str) else None,
               sigma_source=_sigma_source(rec.get("sigma_src")))


def _sigma_source(value: Any) -> str | None:
    """A journal's ``sigma_src``: receiver, estimate, or None (older journals have none)."""
    return value if value in (SIGMA_RECEIVER, SIGMA_ESTIMATE) else None


class JournalExists(InputError):
    """A journal of an earlier run is in the way: it must be recovered or deleted, never overwritten (exit 2)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        super().__init__("a journal from an earlier run is here: rebuild its track from it, or delete it", str(path))


def journal_exists(path: Path) -> InputError:
    """The error for a journal left by an earlier run."""
    return JournalExists(path)


class JournalFailed(WorkFailed):
    """The journal could not be written (disk full, device gone): recording stops (exit 1)."""


class Journal:
    """Append-only JSON-lines file of accepted fixes; line 1 is a header with the settings.

    ``append`` buffers; ``sync`` writes and fsyncs when the oldest unsynced fix is
    :data:`SYNC_S` old (call it on every fix and every idle tick), so a fix is on
    disk within one second of being accepted even after ``kill -9``. A failed write
    raises :class:`JournalFailed` once; what was written before stays readable (at
    worst its last line is torn, which :func:`read_journal` skips).
    """

    def __init__(self, path: Path, header: dict[str, Any]) -> None:
        self.path = Path(path)
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # less the umask
        except FileExistsError:
            raise journal_exists(self.path) from None
        except OSError as exc:
            raise InputError(f"cannot create journal: {exc.strerror}", str(self.path)) from None
        self._fd: int | None = fd
        self._pending: list[bytes] = [(json.dumps({"av4ev_journal": JOURNAL_VERSION, **header}) + "\n").encode()]
        self._pending_bytes = 0
        self._dirty_since: float | None = time.monotonic()
        self.failed: str | None = None  # why writing stopped
        try:
            self._hard_sync()
        except JournalFailed:
            self.close(remove=True)  # a header-only journal would only block the next run
            raise
        fsync_dir(self.path.parent)

    def append(self, fix: Fix) -> None:
        if self._fd is None:
            return
        line = (json.dumps(fix_to_record(fix, time.time()), allow_nan=False) + "\n").encode()
        self._pending.append(line)
        self._pending_bytes += len(line)
        if self._dirty_since is None:
            self._dirty_since = time.monotonic()
        if self._pending_bytes >= JOURNAL_BUFFER_BYTES:  # a fast replay: write as it goes, not all at the end
            self._hard_sync()

    def sync(self, force: bool = False) -> None:
        if self._dirty_since is None or self._fd is None:
            return
        if force or time.monotonic() - self._dirty_since >= SYNC_S:
            self._hard_sync()

    def _hard_sync(self) -> None:
        fd = self._fd
        if fd is None:
            return
        data, self._pending, self._pending_bytes, self._dirty_since = b"".join(self._pending), [], 0, None
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        except OSError as exc:
            self.failed = exc.strerror or str(exc)
            self._close_fd()
            raise JournalFailed(f"cannot write the journal {self.path}: {self.failed}") from None

    def _close_fd(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None

    def close(self, remove: bool) -> None:
        """Write what is pending (unless writing failed before) and close; ``remove`` deletes the file."""
        try:
            self._hard_sync()
        except JournalFailed:
            if not remove:
                raise
        self._close_fd()
        if remove:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            fsync_dir(self.path.parent)


@dataclass(frozen=True)
class JournalContents:
    """What :func:`read_journal` found: the header, the fixes, and the lines it had to skip."""

    header: dict[str, Any]
    fixes: list[Fix]
    bad_lines: int  # unreadable lines before the last one: the journal was damaged
    torn_last: bool  # the last line was cut short (normal after kill -9)


MAX_JOURNAL_BYTES = 1 << 30


def read_journal(path: Path) -> JournalContents:
    """The contents of a journal; InputError (``where`` = the path) if it is not one.

    Only the last line can be torn by a kill; an unreadable line before it is damage, counted apart.
    """
    path = Path(path)
    where = str(path)
    raw = read_input_bytes(path, "a record-waypoints journal", MAX_JOURNAL_BYTES)
    lines = raw.split(b"\n")
    try:
        header = json.loads(lines[0])
    except (ValueError, RecursionError):
        header = None
    if not isinstance(header, dict) or header.get("av4ev_journal") != JOURNAL_VERSION:
        raise InputError("not an av4ev record-waypoints journal (bad first line)", where)
    body = [ln for ln in lines[1:] if ln.strip()]
    fixes: list[Fix] = []
    bad, torn = 0, False
    for i, line in enumerate(body):
        try:
            fixes.append(fix_from_record(json.loads(line)))
        except (ValueError, TypeError, KeyError, AttributeError, RecursionError):
            if i == len(body) - 1 and not raw.endswith(b"\n"):
                torn = True
            else:
                bad += 1
    return JournalContents(header, fixes, bad, torn)


@dataclass(frozen=True)
class GatedFix:
    """A fix that passed the gates: time and position are known, in the local frame (x east, y north, m)."""

    fix: Fix
    time_s: float
    x_m: float
    y_m: float
    sigma_m: float  # horizontal 1-sigma, 0 when the source gives none
    jumped: bool = False  # the receiver was followed to where it jumped (see JUMP_REANCHOR)

    @property
    def xy(self) -> tuple[float, float]:
        return self.x_m, self.y_m


class Recorder:
    """Gating, thinning and loop closure. Feed fixes with :meth:`offer`."""

    def __init__(self, settings: RecorderSettings, journal: Journal | None = None) -> None:
        self.s = settings
        self.journal = journal
        self.min_quality = settings.min_quality
        self.origin: Origin | None = settings.origin
        self.stats = RecorderStats()
        self.fixes: list[Fix] = []  # every accepted fix, for the raw CSV
        self.points: list[tuple[float, float]] = []
        self.point_times: list[float] = []
        self.length_m = 0.0  # along the points
        self.path_m = 0.0  # along the accepted fixes while moving (what was driven)
        self.closed = False
        self._last: GatedFix | None = None  # last accepted fix
        self._jumps: list[GatedFix] = []
        self._closing_best: int | None = None  # index of the point nearest the start while closing
        self._path_xy: tuple[float, float] | None = None  # last accepted position on the path
        self._since_point_m = 0.0  # path length since the last point (spacing mode)
        self._stand_since_s: float | None = None  # receiver time the kart stopped, while closing

    # --- gates ----------------------------------------------------------
    def offer(self, fix: Fix) -> str | None:
        """Gate one fix; returns the rejection reason or None when accepted."""
        self.stats.seen += 1
        self.stats.last = fix
        gated = self._gate(fix)
        if isinstance(gated, str):
            self.stats.rejected[gated] += 1
            return gated
        prev, self._last = self._last, gated
        self.stats.accepted += 1
        self.fixes.append(fix)
        if self.journal is not None:
            self.journal.append(fix)
            self.journal.sync()
        if not self.done:
            self._add_point(gated, prev)
        return None

    def tick(self) -> None:
        """Idle tick: keep the journal promise."""
        if self.journal is not None:
            self.journal.sync()

    def _xy(self, fix: Fix, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """The fix in the local frame. Without a given origin, the first accepted fix is the origin, at
        the altitude of the first fix that has one (until then its altitude is unknown: it moves only z).
        A fix without an altitude is taken at the origin's."""
        if self.origin is None:
            self.origin = Origin(lat_deg, lon_deg, fix.alt_m)
        elif self.s.origin is None:
            self.origin = self.origin.with_altitude(fix.alt_m)
        alt = fix.alt_m if fix.alt_m is not None else self.origin.height_m
        x, y, _ = geodetic_to_local(lat_deg, lon_deg, alt, self.origin, self.s.projection)
        return float(x), float(y)

    def _gate(self, fix: Fix) -> GatedFix | str:
        """The gated fix, or the reason it is rejected (one of REASONS)."""
        lat, lon, t = fix.lat_deg, fix.lon_deg, fix.time_s
        if lat is None or lon is None or not fix.has_position or fix.quality == FixQuality.NONE:
            return "no_fix"
        if fix.quality < self.min_quality:
            return "below_min_fix"
        if t is None or not math.isfinite(t) or (fix.alt_m is not None and not -1000.0 < fix.alt_m < 20000.0):
            return "bad_value"
        x, y = self._xy(fix, lat, lon)
        if not (math.isfinite(x) and math.isfinite(y)):
            return "bad_value"
        sigma = fix.sigma_m if fix.sigma_m is not None and math.isfinite(fix.sigma_m) else 0.0
        g = GatedFix(fix, t, x, y, sigma)
        prev = self._last
        if prev is not None:
            if t - prev.time_s <= 0:
                return "out_of_order"
            if _dist(g.xy, prev.xy) > self._allowed_m(prev, g):
                if not self._consistent_jumps(g):
                    return "jump"
                g = self._follow_jump(g, lat, lon)  # the receiver really is elsewhere
        self._jumps.clear()
        return g

    def _follow_jump(self, g: GatedFix, lat: float, lon: float) -> GatedFix:
        """The fix that re-anchors the path after a consistent jump.

        If nothing but the first point was recorded, that first fix was the outlier: recording
        starts again here (and so does the origin, unless it was given). Otherwise the jump is a
        gap in the path: it is not filled with points.
        """
        if len(self.points) <= 1:
            self.points.clear()
            self.point_times.clear()
            self.length_m = self.path_m = self._since_point_m = 0.0
            self._closing_best = self._path_xy = None
            if self.s.origin is None:
                self.origin = None
                x, y = self._xy(g.fix, lat, lon)
                return GatedFix(g.fix, g.time_s, x, y, g.sigma_m, jumped=True)
        return GatedFix(g.fix, g.time_s, g.x_m, g.y_m, g.sigma_m, jumped=True)

    def _allowed_m(self, a: GatedFix, b: GatedFix) -> float:
        return self.s.max_speed_mps * (b.time_s - a.time_s) + JUMP_SLACK_M + 3.0 * (a.sigma_m + b.sigma_m)

    def _consistent_jumps(self, g: GatedFix) -> bool:
        if self._jumps:
            p = self._jumps[-1]
            if g.time_s - p.time_s <= 0 or _dist(g.xy, p.xy) > self._allowed_m(p, g):
                self._jumps.clear()
        self._jumps.append(g)
        return len(self._jumps) >= JUMP_REANCHOR

    # --- thinning and closure -------------------------------------------------
    def _speed_mps(self, g: GatedFix, prev: GatedFix | None) -> float | None:
        """The receiver's speed, else the speed between the last two accepted fixes."""
        if g.fix.speed_mps is not None:
            return g.fix.speed_mps
        if prev is None:
            return None
        return _dist(g.xy, prev.xy) / (g.time_s - prev.time_s)

    def _add_point(self, g: GatedFix, prev: GatedFix | None) -> None:
        xy, t = g.xy, g.time_s
        speed = self._speed_mps(g, prev)
        self.stats.speed_mps = speed
        if not self.points:
            self._append(xy, t)
            self._path_xy = xy
            return
        if g.jumped:  # a gap: the path goes on from here, nothing is drawn across it
            self._path_xy, self._since_point_m = xy, 0.0
            return
        if speed is not None and speed < self.s.min_speed_mps:
            self.stats.stationary += 1
            self._path_xy = xy  # jitter while standing still is not path
            self._standing(t)
            return
        self._stand_since_s = None
        p = self._path_xy if self._path_xy is not None else self.points[-1]
        seg = _dist(xy, p)
        self.path_m += seg
        self._path_xy = xy
        if self.s.period_s is not None:
            d = _dist(xy, self.points[-1])
            if t - self.point_times[-1] >= self.s.period_s and d >= MIN_MOVE_M:
                self._append(xy, t, d)
                self._check_closure()
            return
        # spacing: points every spacing_m of arc length along the path of fixes (linear in between)
        spacing = self.s.spacing_m if self.s.spacing_m is not None else 0.5
        pos = 0.0  # distance along this segment already used
        while seg > 0 and self._since_point_m + (seg - pos) >= spacing and not self.done:
            pos += spacing - self._since_point_m
            a = pos / seg
            q = (p[0] + a * (xy[0] - p[0]), p[1] + a * (xy[1] - p[1]))
            self._append(q, t, _dist(q, self.points[-1]))
            self._since_point_m = 0.0
            self._check_closure()
        self._since_point_m += seg - pos

    def _append(self, xy: tuple[float, float], t: float, d: float = 0.0) -> None:
        self.points.append(xy)
        self.point_times.append(t)
        self.length_m += d

    def _dist_to_start(self, i: int) -> float:
        return _dist(self.points[i], self.points[0])

    @property
    def closing(self) -> bool:
        """Back near the start after min_length_m: the lap ends when the distance stops falling."""
        return self._closing_best is not None and not self.closed

    def _check_closure(self) -> None:
        """After a new point: start closing, or close once the distance to the start stops falling."""
        if not self.s.auto_close:
            return
        i = len(self.points) - 1
        d = self._dist_to_start(i)
        if self._closing_best is None:
            if self.length_m >= self.s.min_length_m and d <= self.s.close_radius_m:
                self._closing_best = i
            return
        if d < self._dist_to_start(self._closing_best):
            self._closing_best = i
        else:  # moving away again
            self.finish_closure()

    def _standing(self, t: float) -> None:
        """A stationary fix: while closing, standing CLOSE_STAND_S ends the lap."""
        if not self.closing:
            return
        if self._stand_since_s is None:
            self._stand_since_s = t
        elif t - self._stand_since_s >= CLOSE_STAND_S:
            self.finish_closure()

    def source_quiet(self) -> None:
        """The source has sent no fix for CLOSE_QUIET_S: while closing, that ends the lap."""
        if self.closing:
            self.finish_closure()

    def finish_closure(self) -> None:
        """End the lap at the point nearest the start; drop points that would overlap the start."""
        if self._closing_best is None or self.closed:
            return
        keep = self._closing_best + 1
        # the end must not lie on top of the start: drop end points closer than half the spacing
        step = self.s.spacing_m if self.s.spacing_m is not None else float(
            np.median(np.hypot(*np.diff(np.asarray(self.points), axis=0).T)))
        while keep > 3 and self._dist_to_start(keep - 1) < 0.5 * step:
            keep -= 1
        del self.points[keep:], self.point_times[keep:]
        pts = np.asarray(self.points)
        self.length_m = float(np.hypot(*np.diff(pts, axis=0).T).sum())
        self.closed = True

    @property
    def done(self) -> bool:
        """The lap is closed: recording can stop."""
        return self.closed

    def finish(self) -> None:
        """End of recording: close a lap that was being closed."""
        if self.s.auto_close and self._closing_best is not None:
            self.finish_closure()

    # --- output -------------------------------------------------------------------
    @property
    def loop_length_m(self) -> float:
        """Path length including the closing segment of a closed loop."""
        if self.closed and len(self.points) > 1:
            return self.length_m + self._dist_to_start(len(self.points) - 1)
        return self.length_m

    def no_track_reason(self) -> str | None:
        """Why no track can be built (None if it can)."""
        if not self.fixes:
            return "no fix passed the gates"
        if len(self.points) >= 3:
            return None
        if self.path_m < MOVED_M:
            return (f"the receiver did not move ({self.stats.accepted} accepted fixes, {len(self.points)} "
                    f"point(s); a track needs 3 points, made while moving faster than "
                    f"{self.s.min_speed_mps:g} m/s)")
        rule = (f"{self.s.spacing_m:g} m apart" if self.s.spacing_m is not None
                else f"{self.s.period_s:g} s apart")
        return (f"the path is {self.path_m:.1f} m long, which made {len(self.points)} point(s) {rule}; "
                "a track needs 3 (record with a smaller spacing or period)")

    def build_track(self, name: str, source: str, path: Path | None = None) -> Track:
        """The Track of the points so far (see :func:`build_track`)."""
        return build_track(np.asarray(self.points, dtype=float), self.closed, self.s, self.origin, name, source,
                           path)


def build_track(pts: np.ndarray, closed: bool, s: RecorderSettings, origin: Origin | None, name: str, source: str,
                path: Path | None = None) -> Track:
    """Track from recorded points. A boundary (``what`` left/right) is stored as that boundary and
    the centre line is it shifted ``half_width_m`` towards the track (right of a left edge)."""
    pts = _dedupe(pts, closed)
    hw = np.full(len(pts), s.half_width_m)
    left = right = None
    center = pts
    if s.what != "centerline":
        n_left = left_normals(pts, closed)
        center = pts - n_left * s.half_width_m if s.what == "left" else pts + n_left * s.half_width_m
        center = _dedupe(center, closed)
        if len(center) != len(pts):
            hw = np.full(len(center), s.half_width_m)
        if s.what == "left":
            left = pts
        else:
            right = pts
    return Track(name=name, xy_m=center, w_right_m=hw, w_left_m=hw.copy(), closed=closed, origin=origin,
                 projection=s.projection, source=source, left_m=left, right_m=right, path=path)


def _dedupe(pts: np.ndarray, closed: bool) -> np.ndarray:
    """Drop points that would round to the previous one in the file (``track.repeated_points``)."""
    return pts[~repeated_points(pts, closed)]


CSV_COLUMNS = ("time_s", "utc", "lat_deg", "lon_deg", "alt_m", "quality", "sigma_m", "sats", "hdop", "speed_mps",
               "course_deg", "sigma_source")


def fixes_csv_text(fixes: list[Fix]) -> str:
    """The raw accepted fixes as CSV (header row, one row per fix, empty cell = unknown)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)

    def c(v: Any, fmt: str = "") -> str:
        return "" if v is None else (format(v, fmt) if fmt else str(v))

    for f in fixes:
        w.writerow([c(f.time_s, ".3f"), c(f.utc), c(f.lat_deg, ".10f"), c(f.lon_deg, ".10f"), c(f.alt_m, ".3f"),
                    f.quality.label, c(f.sigma_m, ".4f"), c(f.sats), c(f.hdop, ".2f"), c(f.speed_mps, ".3f"),
                    c(f.course_deg, ".2f"), c(f.sigma_source)])
    return buf.getvalue()


def _dist(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def beside(output: Path, suffix: str) -> Path:
    """``tracks/x.yaml`` -> ``tracks/x.yaml.journal`` style sibling (suffix appended to the full name)."""
    return output.with_name(output.name + suffix)
