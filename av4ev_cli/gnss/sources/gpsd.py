"""gpsd's JSON protocol: ``?WATCH``, TPV (position, mode, status, speed, track, eph) plus SKY and GST reports,
and ATT reports' true heading (a dual-antenna receiver's, which gpsd turns from ``$xxHDT`` and
u-blox/Septentrio attitude messages into ATT).

Altitude: TPV's ``altHAE`` (above the WGS84 ellipsoid, the project's one datum); an older gpsd's
``altMSL``/``alt`` counts only with its ``geoidSep`` (none: no altitude). Accuracy: the receiver's
own figures, gpsd's GST report of the same epoch (``lat``/``lon`` 1-sigma, metres), are preferred
to TPV's ``eph``, which gpsd 3.22 makes from the HDOP when the receiver sends no error statistics
(an RTK-fixed lap shows 11.4 m); ``eph`` is kept as ``sigma_source`` "estimate". Satellites used and
HDOP come from the latest SKY report (gpsd sends SKY when the receiver sends GSV/GSA).

Fields relied on (gpsd_json(5), "ATT"): ``class`` "ATT" and ``heading``, degrees from true north,
optional. ``mheading`` (magnetic), ``yaw``, ``pitch``, ``roll`` and ``time`` are not used. gpsd sends
ATT to every JSON watcher: ``?WATCH`` has no attribute for it (and gpsd answers an unknown one with
``ERROR "Invalid WATCH"`` and no watcher mode), so the request stays ``enable`` + ``json``.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import socket
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import SIGMA_ESTIMATE, SIGMA_RECEIVER, Fix, quality_from_gpsd
from av4ev_cli.gnss.heading import GPSD_ATT, Heading
from av4ev_cli.gnss.sources.base import (
    CHUNK_BYTES,
    TICK_S,
    Item,
    Source,
    SourceEvent,
    close_quietly,
    finite_or_none,
    reconnect,
)

GPSD_DEFAULT = "127.0.0.1:2947"
MAX_GPSD_LINE = 1 << 20
GST_MATCH_S = 1.5  # a GST report this close in time to a TPV is that epoch's (or the one before)


def parse_host_port(text: str, where: str = "server") -> tuple[str, int]:
    """gpsd's ``HOST[:PORT]`` (IPv6 as ``[::1]:2947``) -> (host, port); default port 2947."""
    from av4ev_cli.netaddr import parse_host_port as parse

    return parse(text, 2947, where)


def _num(obj: dict, key: str) -> float | None:
    return finite_or_none(obj.get(key))


def _iso_time(text: Any) -> float | None:
    if not isinstance(text, str) or not text:
        return None
    try:
        t = dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    return t.timestamp()


def _altitude_hae(tpv: dict) -> float | None:
    """Metres above the WGS84 ellipsoid: ``altHAE``, else ``altMSL`` (or the old ``alt``) + ``geoidSep``."""
    hae = _num(tpv, "altHAE")
    if hae is not None:
        return hae
    msl, sep = _num(tpv, "altMSL"), _num(tpv, "geoidSep")
    if msl is None:
        msl = _num(tpv, "alt")
    return msl + sep if msl is not None and sep is not None else None


def gst_sigma_m(gst: dict | None, time_s: float | None) -> float | None:
    """Horizontal 1-sigma (m) of a gpsd GST report (its ``lat`` and ``lon`` errors) for a TPV at
    ``time_s``; None without a report, or when the report is not of that time (within GST_MATCH_S)."""
    if not gst or time_s is None:
        return None
    t, sd_lat, sd_lon = _iso_time(gst.get("time")), _num(gst, "lat"), _num(gst, "lon")
    if t is None or abs(t - time_s) > GST_MATCH_S or sd_lat is None or sd_lon is None or sd_lat < 0 or sd_lon < 0:
        return None
    return math.hypot(sd_lat, sd_lon)


def _sky_figures(sky: dict | None) -> tuple[int | None, float | None]:
    """(satellites used, HDOP) of a SKY report: ``uSat``, or the satellites marked used. None used is
    "not known yet", not 0: gpsd's first SKY of a session comes from GSV alone, before any GSA."""
    if not sky:
        return None, None
    used = _num(sky, "uSat")
    if used is None and isinstance(sky.get("satellites"), list):
        used = float(sum(1 for s in sky["satellites"] if isinstance(s, dict) and s.get("used")))
    return (int(used) if used else None), _num(sky, "hdop")


def fix_from_tpv(tpv: dict, sky: dict | None = None, gst: dict | None = None) -> Fix:
    """A gpsd TPV report (plus the latest SKY for satellites/HDOP, and the latest GST for the
    receiver's own sigma) -> Fix."""
    mode, status = _num(tpv, "mode"), _num(tpv, "status")
    quality = quality_from_gpsd(int(mode) if mode is not None else None,
                                int(status) if status is not None else None)
    t = tpv.get("time")
    time_s = _iso_time(t)
    sigma, source = gst_sigma_m(gst, time_s), SIGMA_RECEIVER
    if sigma is None:
        sigma, epx, epy, source = _num(tpv, "eph"), _num(tpv, "epx"), _num(tpv, "epy"), SIGMA_ESTIMATE
        if sigma is None and epx is not None and epy is not None:
            sigma = math.hypot(epx, epy)
    sats, hdop = _sky_figures(sky)
    return Fix(time_s=time_s, lat_deg=_num(tpv, "lat"), lon_deg=_num(tpv, "lon"), alt_m=_altitude_hae(tpv),
               quality=quality, sats=sats, hdop=hdop, sigma_m=sigma, speed_mps=_num(tpv, "speed"),
               course_deg=_num(tpv, "track"), utc=t if isinstance(t, str) else None, diff_age_s=_num(tpv, "dgpsAge"),
               sigma_source=source if sigma is not None else None)


def heading_from_att(att: dict) -> Heading | None:
    """A gpsd ATT report -> its true heading (deg, clockwise from north, kind "gpsd ATT"); None when
    ``heading`` is missing, not a number, NaN/inf or outside [0, 360)."""
    v = finite_or_none(att.get("heading"))
    if v is None or not 0.0 <= v < 360.0:
        return None
    return Heading(v, GPSD_ATT)


@dataclass
class GpsdCounts:
    """What a gpsd source skipped or passed on, since it was opened (all connections)."""

    att_headings: int = 0  # ATT reports passed on as a Heading
    att_no_heading: int = 0  # ATT reports without a "heading" (pitch/roll only, a compass's mheading)
    att_bad: int = 0  # ATT reports whose heading is not a finite number in [0, 360)
    bad_lines: int = 0  # lines that are not a JSON object (truncated, garbage)


class GpsdSource(Source):
    """A :class:`Source` whose items are :class:`Fix`, :class:`SourceEvent`, ``None`` ticks and also
    :class:`~av4ev_cli.gnss.heading.Heading` (from ATT); ``counts`` tells what was skipped."""

    def __init__(self, label: str, items: Iterator[Item], counts: GpsdCounts) -> None:
        super().__init__(label, items)
        self.counts = counts


WATCH = b'?WATCH={"enable":true,"json":true}\n'


class _ReportLines:
    """gpsd's byte stream cut into report lines (newline ended; a line longer than MAX_GPSD_LINE is
    dropped and counted as bad)."""

    def __init__(self, counts: GpsdCounts) -> None:
        self.counts = counts
        self._buf = b""

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        *lines, self._buf = self._buf.split(b"\n")
        if len(self._buf) > MAX_GPSD_LINE:
            self._buf = b""
            self.counts.bad_lines += 1
        return lines

    def reset(self) -> None:
        """Forget a partial line (the connection it came on is gone)."""
        self._buf = b""


class _Reports:
    """Items of gpsd's reports: TPV -> Fix (with the latest SKY and GST), ATT -> Heading, ERROR -> a note;
    the other classes (VERSION, DEVICES, WATCH, DEVICE, ...) are skipped."""

    def __init__(self, counts: GpsdCounts) -> None:
        self.counts = counts
        self.sky: dict | None = None  # kept over a reconnect, as the receiver's sky does not change
        self.gst: dict | None = None  # the latest GST report (used only for a TPV of its time)

    def items(self, line: bytes) -> Iterator[Item]:
        try:
            obj = json.loads(line)
        except (ValueError, RecursionError):
            if line.strip():
                self.counts.bad_lines += 1
            return
        if not isinstance(obj, dict):
            self.counts.bad_lines += 1
            return
        cls = obj.get("class")
        if cls == "SKY":
            self.sky = obj
        elif cls == "GST":
            self.gst = obj
        elif cls == "TPV":
            yield fix_from_tpv(obj, self.sky, self.gst)
        elif cls == "ATT":
            yield from self._heading(obj)
        elif cls == "ERROR":
            yield SourceEvent("note", f"gpsd: {obj.get('message', '')}")

    def _heading(self, att: dict) -> Iterator[Item]:
        head = heading_from_att(att)
        if head is not None:
            self.counts.att_headings += 1
            yield head
        elif "heading" in att:
            self.counts.att_bad += 1
        else:
            self.counts.att_no_heading += 1


def _connect(host: str, port: int) -> socket.socket:
    """A connection to gpsd with the WATCH sent; reads time out after TICK_S (the idle tick)."""
    sock = socket.create_connection((host, port), timeout=2.0)
    sock.settimeout(TICK_S)
    sock.sendall(WATCH)
    return sock


def gpsd(server: str = GPSD_DEFAULT) -> GpsdSource:
    """TPV reports (as Fix) and ATT headings (as Heading) from gpsd's JSON protocol at ``server``
    (HOST[:PORT]); reconnects with backoff if gpsd goes away. InputError (``server``) if the address
    is bad or gpsd cannot be reached at first. Bad lines and unusable ATT reports are counted
    (``counts``) and skipped."""
    host, port = parse_host_port(server)
    counts = GpsdCounts()
    try:
        sock = _connect(host, port)
    except OSError as exc:
        raise InputError(f"cannot connect to gpsd at {host}:{port}: {exc.strerror or exc}", "server") from None
    return GpsdSource(f"gpsd {host}:{port}", _read(sock, host, port, counts), counts)


def _read(sock: socket.socket, host: str, port: int, counts: GpsdCounts) -> Iterator[Item]:
    """The items of a gpsd connection, reconnecting when it is lost; a tick when nothing came for TICK_S.

    ``failures`` counts the losses since the last Fix or Heading, so a gpsd that hangs up at once is
    retried ever more slowly (:func:`reconnect`).
    """
    lines, reports = _ReportLines(counts), _Reports(counts)
    failures = 0
    try:
        while True:
            try:
                data = sock.recv(CHUNK_BYTES)
                if not data:
                    raise ConnectionError("gpsd closed the connection")
            except TimeoutError:
                yield None
                continue
            except OSError as exc:
                close_quietly(sock)
                lines.reset()
                yield SourceEvent("disconnected", f"gpsd {host}:{port} lost ({exc}); reconnecting")
                sock = yield from reconnect(lambda: _connect(host, port), (OSError,), failures, f"gpsd {host}:{port}")
                failures += 1
                continue
            for line in lines.feed(data):
                for item in reports.items(line):
                    if isinstance(item, (Fix, Heading)):
                        failures = 0
                    yield item
    finally:
        close_quietly(sock)


MAX_GPSD_CAPTURE_BYTES = 1 << 30  # hours of gpsd JSON at 20 Hz


def gpsd_capture(path: Path) -> GpsdSource:
    """The items of a captured gpsd JSON stream (``gpspipe -w > FILE``: one report a line), read whole here;
    the same report handling as :func:`gpsd`."""
    from av4ev_cli.files import read_input_bytes

    data = read_input_bytes(path, "a gpsd capture", MAX_GPSD_CAPTURE_BYTES)
    counts = GpsdCounts()
    reports = _Reports(counts)

    def gen() -> Iterator[Item]:
        for line in data.splitlines():
            if len(line) <= MAX_GPSD_LINE:
                yield from reports.items(line)
            else:
                counts.bad_lines += 1

    return GpsdSource(f"gpsd capture {path}", gen(), counts)
