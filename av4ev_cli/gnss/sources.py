"""Where fixes come from: serial port, NMEA file, gpsd, MCAP bag, simulator.

Every source is an iterator of :data:`Item`: a :class:`Fix`, a :class:`SourceEvent`
(something to tell the user, e.g. a reconnect), or ``None``, an idle tick that
live sources yield at least every :data:`TICK_S` seconds so the caller can
flush its journal and redraw. File sources run as fast as possible unless
``realtime`` is set. Opening errors are :class:`InputError`; a live receiver that
goes away is retried with backoff and reported as events.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import math
import socket
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from av4ev_cli.errors import InputError
from av4ev_cli.gnss.fix import Fix, quality_from_gpsd, quality_from_navsatfix, quality_from_sigma
from av4ev_cli.gnss.inputs import read_input_bytes
from av4ev_cli.gnss.nmea import NmeaStreamParser

TICK_S = 0.1  # live sources yield an idle tick at least this often
CHUNK_BYTES = 65536
BACKOFF_S = (0.5, 1.0, 2.0, 4.0, 5.0)  # reconnect delays; the last repeats
GPSD_DEFAULT = "127.0.0.1:2947"
MAX_GPSD_LINE = 1 << 20


@dataclass(frozen=True)
class SourceEvent:
    """Something the user should hear about: ``kind`` is disconnected, reconnected, note."""

    kind: str
    message: str


Item = Fix | SourceEvent | None


def _sleep(seconds: float) -> Iterator[None]:
    """Sleep in TICK_S steps, yielding ticks (keeps Ctrl-C, SIGTERM and the journal responsive)."""
    end = time.monotonic() + seconds
    while True:
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(TICK_S, left))
        yield None


def _paced(items: Iterator[Item], realtime: bool) -> Iterator[Item]:
    """Pass items through; with ``realtime`` wait so fixes come at their receiver-time spacing."""
    if not realtime:
        yield from items
        return
    t0_wall = t0_fix = None
    for item in items:
        if isinstance(item, Fix) and item.time_s is not None:
            if t0_wall is None:
                t0_wall, t0_fix = time.monotonic(), item.time_s
            else:
                yield from _sleep(max(0.0, (item.time_s - t0_fix) - (time.monotonic() - t0_wall)))
        yield item


# --- NMEA file -------------------------------------------------------------
MAX_NMEA_FILE_BYTES = 1 << 30  # 1 GiB: hours of 20 Hz NMEA mixed with binary


def nmea_file(path: Path, parser: NmeaStreamParser, realtime: bool = False) -> Iterator[Item]:
    """Fixes of a captured NMEA stream (any bytes: binary and comments are skipped).

    The file is read whole here, so a file that cannot be read fails before the recording starts.
    """
    data = read_input_bytes(path, "an NMEA capture", MAX_NMEA_FILE_BYTES)

    def gen() -> Iterator[Item]:
        for i in range(0, len(data), CHUNK_BYTES):
            yield from parser.feed(data[i:i + CHUNK_BYTES])
        yield from parser.flush()

    return _paced(gen(), realtime)


# --- serial port -------------------------------------------------------------
def serial_port(device: str, baud: int, parser: NmeaStreamParser,
                opener: Callable[..., Any] | None = None) -> Iterator[Item]:
    """NMEA from a serial port, read in chunks; reconnects with backoff if the device goes away.

    The first open failing is an InputError (wrong device name); later failures are retried.
    """
    import serial

    open_port = opener or (lambda: serial.Serial(device, baud, timeout=TICK_S))
    try:
        port = open_port()
    except (serial.SerialException, OSError, ValueError) as exc:
        raise InputError(f"cannot open serial port: {exc}", f"--port {device}") from None

    errors = (serial.SerialException, OSError, ValueError)

    def gen() -> Iterator[Item]:
        nonlocal port
        failures = 0
        try:
            while True:
                try:
                    data = port.read(max(1, port.in_waiting))
                    if data:
                        failures = 0
                        more = port.in_waiting
                        if more:
                            data += port.read(min(more, CHUNK_BYTES))
                        yield from parser.feed(data)
                    else:  # the line went quiet: the epoch is complete
                        yield from parser.flush()
                        yield None
                    continue
                except errors as exc:
                    err = exc
                yield from parser.flush()
                _close(port)
                yield SourceEvent("disconnected", f"serial port {device} lost ({err}); reconnecting")
                port = yield from _reconnect(open_port, errors, failures, f"serial port {device}")
                failures += 1
        finally:
            _close(port)

    return gen()


def _close(port: Any) -> None:
    with contextlib.suppress(Exception):
        port.close()


def _reconnect(open_link: Callable[[], Any], errors: tuple[type[BaseException], ...], failures: int,
               name: str) -> Generator[Item, None, Any]:
    """Re-open a lost link with backoff, yielding ticks; returns the new handle.

    ``failures`` counts losses since data last arrived, so a link that connects and
    drops again at once (a flapping device or a gpsd that closes at once) waits longer
    each time instead of retrying every half second.
    """
    attempts = 0
    while True:
        yield from _sleep(BACKOFF_S[min(failures + attempts, len(BACKOFF_S) - 1)])
        attempts += 1
        try:
            link = open_link()
        except errors:
            yield None
            continue
        yield SourceEvent("reconnected", f"{name} back after {attempts} attempt(s)")
        return link


# --- gpsd ------------------------------------------------------------------------
def parse_host_port(text: str, where: str = "--gpsd-server") -> tuple[str, int]:
    """``HOST[:PORT]`` (IPv6 as ``[::1]:2947``) -> (host, port); default port 2947."""
    text = (text or "").strip()
    host, port = text, "2947"
    if text.startswith("["):
        end = text.find("]")
        if end < 0:
            raise InputError(f"expected HOST:PORT, got {text!r}", where)
        host, rest = text[1:end], text[end + 1:]
        if rest:
            if not rest.startswith(":"):
                raise InputError(f"expected HOST:PORT, got {text!r}", where)
            port = rest[1:]
    elif text.count(":") == 1:
        host, port = text.split(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"expected HOST:PORT with a port 1-65535, got {text!r}", where)
    return host, int(port)


def _num(obj: dict, key: str) -> float | None:
    return _fnum(obj.get(key))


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


def fix_from_tpv(tpv: dict, sky: dict | None = None) -> Fix:
    """A gpsd TPV report (plus the latest SKY for satellites/HDOP) -> Fix."""
    mode, status = _num(tpv, "mode"), _num(tpv, "status")
    quality = quality_from_gpsd(int(mode) if mode is not None else None,
                                int(status) if status is not None else None)
    sigma, epx, epy = _num(tpv, "eph"), _num(tpv, "epx"), _num(tpv, "epy")
    if sigma is None and epx is not None and epy is not None:
        sigma = math.hypot(epx, epy)
    sats = hdop = None
    if sky:
        hdop = _num(sky, "hdop")
        used = _num(sky, "uSat")
        if used is None and isinstance(sky.get("satellites"), list):
            used = float(sum(1 for s in sky["satellites"] if isinstance(s, dict) and s.get("used")))
        sats = int(used) if used is not None else None
    alt = _num(tpv, "altHAE")
    if alt is None:
        alt = _num(tpv, "alt")
    t = tpv.get("time")
    return Fix(time_s=_iso_time(t), lat_deg=_num(tpv, "lat"), lon_deg=_num(tpv, "lon"), alt_m=alt,
               quality=quality, sats=sats, hdop=hdop, sigma_m=sigma, speed_mps=_num(tpv, "speed"),
               course_deg=_num(tpv, "track"), utc=t if isinstance(t, str) else None)


WATCH = b'?WATCH={"enable":true,"json":true}\n'


def gpsd(server: str) -> Iterator[Item]:
    """TPV reports from gpsd's JSON protocol; reconnects with backoff if gpsd goes away."""
    host, port = parse_host_port(server)

    def connect() -> socket.socket:
        sock = socket.create_connection((host, port), timeout=2.0)
        sock.settimeout(TICK_S)
        sock.sendall(WATCH)
        return sock

    try:
        sock = connect()
    except OSError as exc:
        raise InputError(f"cannot connect to gpsd: {exc.strerror or exc}", f"--gpsd-server {host}:{port}") from None

    def gen() -> Iterator[Item]:
        nonlocal sock
        sky: dict | None = None
        buf = b""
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
                    _close(sock)
                    buf = b""
                    yield SourceEvent("disconnected", f"gpsd {host}:{port} lost ({exc}); reconnecting")
                    sock = yield from _reconnect(connect, (OSError,), failures, f"gpsd {host}:{port}")
                    failures += 1
                    continue
                buf += data
                *lines, buf = buf.split(b"\n")
                if len(buf) > MAX_GPSD_LINE:
                    buf = b""
                for line in lines:
                    try:
                        obj = json.loads(line)
                    except (ValueError, RecursionError):
                        continue
                    if not isinstance(obj, dict):
                        continue
                    cls = obj.get("class")
                    if cls == "SKY":
                        sky = obj
                    elif cls == "TPV":
                        failures = 0
                        yield fix_from_tpv(obj, sky)
                    elif cls == "ERROR":
                        yield SourceEvent("note", f"gpsd: {obj.get('message', '')}")
        finally:
            _close(sock)

    return gen()


# --- MCAP bag ---------------------------------------------------------------------
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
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
    sec, nsec = _get(st, "sec"), _get(st, "nanosec", _get(st, "nsec", 0))
    if isinstance(sec, (int, float)) and isinstance(nsec, (int, float)) and (sec or nsec):
        return float(sec) + float(nsec) * 1e-9
    return log_time_ns * 1e-9


def _fnum(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if math.isfinite(v) else None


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
    return Fix(time_s=t, lat_deg=_fnum(_get(msg, "latitude")), lon_deg=_fnum(_get(msg, "longitude")),
               alt_m=_fnum(_get(msg, "altitude")), quality=quality, sigma_m=sigma, utc=utc)


def _usable(ch: Any, sc: Any) -> bool:
    name = sc.name if sc else ""
    return (name == NAVSATFIX and ch.message_encoding == "cdr"
            or name in LOCATIONFIX and ch.message_encoding in ("json", "cdr"))


def _read_index(f: Any, where: str) -> tuple[dict[str, tuple[Any, Any]], list[tuple[Any, Any, Any]] | None,
                                             str | None]:
    """(channels by topic, messages, note) of an MCAP file.

    An intact file is read through its summary and ``messages`` is None (read lazily later).
    A file without a readable summary (the recorder was killed, the copy was cut short) is
    scanned from the start up to the damage: its GNSS messages come back in log-time order,
    with a note saying how far the scan got.
    """
    from mcap.reader import NonSeekingReader, make_reader

    try:
        summary = make_reader(f).get_summary()
    except Exception:  # mcap raises its own errors (and struct/OS errors) for bad footers
        summary = None
    if summary is not None:
        return {ch.topic: (ch, summary.schemas.get(ch.schema_id)) for ch in summary.channels.values()}, None, None
    f.seek(0)
    channels: dict[str, tuple[Any, Any]] = {}
    messages: list[tuple[Any, Any, Any]] = []
    damage = None
    try:
        for sc, ch, m in NonSeekingReader(f).iter_messages(log_time_order=False):
            channels.setdefault(ch.topic, (ch, sc))
            if _usable(ch, sc):
                messages.append((sc, ch, m))
    except Exception as exc:
        damage = str(exc) or type(exc).__name__
    if not channels:
        why = f"damaged before its first message: {damage}" if damage else "no messages"
        raise InputError(f"not a readable MCAP file ({why})", where)
    messages.sort(key=lambda t: t[2].log_time)
    note = "MCAP file has no index (cut short?): read from the start" + (
        f" up to the damage ({damage})" if damage else "")
    return channels, messages, note


def _choose_topics(channels: dict[str, tuple[Any, Any]], topic: str | None, where: str) -> list[str]:
    usable = sorted(t for t, (ch, sc) in channels.items() if _usable(ch, sc))
    if topic is not None:
        if topic not in usable:
            raise InputError(f"no NavSatFix/LocationFix topic {topic!r}; topics: {', '.join(sorted(channels)) or 'none'}",
                             where)
        return [topic]
    if not usable:
        raise InputError(f"no {NAVSATFIX} (CDR) or foxglove.LocationFix (JSON) channel", where)
    if len(usable) > 1:
        raise InputError(f"several GNSS topics ({', '.join(usable)}): choose one with --topic", where)
    return usable


def bag(path: Path, topic: str | None = None, realtime: bool = False) -> Iterator[Item]:
    """NavSatFix (CDR) or LocationFix (JSON or CDR) messages of an MCAP file, in log-time order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    where = f"--bag {path}"
    if not path.is_file():
        raise InputError("file not found" if not path.exists() else "is not a file", where)
    try:
        f = path.open("rb")
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", where) from None
    try:
        channels, scanned, note = _read_index(f, where)
        chosen = _choose_topics(channels, topic, where)
    except BaseException:
        f.close()
        raise
    ros2 = DecoderFactory()

    def gen() -> Iterator[Item]:
        decoders: dict[int, Callable[[bytes], Any]] = {}
        with f:
            if note is not None:
                yield SourceEvent("note", note)
            try:
                if scanned is None:
                    messages = make_reader(f).iter_messages(topics=chosen, log_time_order=True)
                else:
                    messages = iter([t for t in scanned if t[1].topic in chosen])
                for sc, ch, m in messages:
                    name = sc.name if sc else ""
                    try:
                        if ch.message_encoding == "json":
                            obj = json.loads(m.data)
                        else:
                            if ch.id not in decoders:
                                decoders[ch.id] = ros2.decoder_for(ch.message_encoding, sc)
                            obj = decoders[ch.id](m.data)
                    except Exception:
                        yield SourceEvent("note", f"undecodable message on {ch.topic} at {m.log_time} ns")
                        continue
                    yield fix_from_message(name, obj, m.log_time)
            except Exception as exc:  # a corrupt chunk: stop with what was read
                yield SourceEvent("note", f"bag read stopped early: {exc}")

    return _paced(gen(), realtime)


# --- simulator ----------------------------------------------------------------------
def simulator(track: Any, parser: NmeaStreamParser, realtime: bool = False) -> Iterator[Item]:
    """The simulated receiver (:mod:`av4ev_cli.gnss.sim`) through the NMEA parser."""
    from av4ev_cli.gnss.sim import SIM_START, simulate

    start = dt.datetime.now(dt.UTC) if realtime else SIM_START
    track.require_origin("the simulated receiver")

    def gen() -> Iterator[Item]:
        t0 = time.monotonic()
        for t, data in simulate(track, start=start):
            if realtime:
                yield from _sleep(t - (time.monotonic() - t0))
            yield from parser.feed(data)
            if realtime:  # a live receiver's line goes quiet between epochs
                yield from parser.flush()
        yield from parser.flush()

    return gen()
