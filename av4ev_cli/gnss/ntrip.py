"""NTRIP client: RTCM 3 corrections from a caster, forwarded frame by frame to the receiver.

The request is plain HTTP (NTRIP 1 or 2, Basic auth, optional TLS); the RTCM framing and CRC check
are pyrtcm's (``RTCMReader``): only whole frames with a good CRC are written to the output, bytes of
bad frames are counted and dropped. For VRS mountpoints the receiver's own position goes back to the
caster as GGA every ``gga_interval_s``. A dropped stream reconnects with backoff in a background
thread. The password is given by the caller, kept only in this object, and scrubbed from every
message (:func:`redact`); labels never hold it.

pygnssutils' GNSSNTRIPClient is not used for the stream: it drops the RTCM bytes that arrive in the
same read as the response header, debug-logs the Authorization header and reports errors only
through a GUI callback; its mountpoint distance helper is used for the source table.
"""

from __future__ import annotations

import base64
import contextlib
import datetime as dt
import queue
import re
import socket
import ssl
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Protocol
from urllib.parse import unquote

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.gnss.fix import Fix
from av4ev_cli.gnss.rtcm import ChunkedStream, FramingStats, RtcmFramer, StreamStopped
from av4ev_cli.gnss.sources.base import BACKOFF_S, SourceEvent
from av4ev_cli.netaddr import format_host_port

DEFAULT_PORT = 2101
GGA_INTERVAL_S = 10.0
IDLE_TIMEOUT_S = 20.0  # a stream silent this long is taken as dropped
CONNECT_TIMEOUT_S = 5.0
POLL_S = 0.1  # socket read timeout: how often the reader checks stop and GGA
MAX_HEADER_BYTES = 16384
MAX_TABLE_BYTES = 4 << 20
TABLE_DEADLINE_S = 10.0  # a source table (or a refusal's text) must arrive within this
USER_AGENT = "NTRIP av4ev"


class Writable(Protocol):
    def write(self, data: bytes, /) -> Any: ...


@dataclass(frozen=True)
class NtripUrl:
    """``ntrip://USER@HOST:PORT/MOUNTPOINT`` (``ntrips://`` for TLS), without a password."""

    host: str
    port: int
    mountpoint: str
    user: str
    tls: bool = False
    version: int = 2

    @property
    def label(self) -> str:
        """The URL as shown to the user and stored in files (never a password)."""
        scheme = "ntrips" if self.tls else "ntrip"
        who = f"{self.user}@" if self.user else ""
        return f"{scheme}://{who}{format_host_port(self.host, self.port)}/{self.mountpoint} (NTRIP {self.version})"


def parse_url(text: str, version: int = 2) -> NtripUrl:
    """Parse an NTRIP URL. InputError (``url``) if malformed or if it holds a password (the text of a
    URL with a password is never repeated)."""
    if version not in (1, 2):
        raise InputError(f"expected 1 or 2, got {version}", "version")
    text = (text or "").strip()
    scheme, sep, rest = text.partition("://")
    if not sep or scheme.lower() not in ("ntrip", "ntrips"):
        raise InputError(f"expected ntrip://USER@HOST:PORT/MOUNTPOINT or ntrips://..., got {text!r}", "url")
    authority, slash, mount = rest.partition("/")
    user = ""
    if "@" in authority:
        user, _, authority = authority.rpartition("@")
        if ":" in user:
            raise InputError("the URL holds a password; give only USER@ in it and the password apart "
                             "(it is never taken from the command line)", "url")
        user = unquote(user)
    from av4ev_cli.netaddr import parse_host_port

    if authority.count(":") > 1 and not authority.startswith("["):
        raise InputError(f"an IPv6 address takes brackets in a URL: ntrip://USER@[::1]:2101/MOUNTPOINT, got {text!r}",
                         "url")
    host, port = parse_host_port(authority, DEFAULT_PORT, "url")
    mount = unquote(mount.strip("/"))
    if not slash or not mount:
        raise InputError(f"no mountpoint in {text!r}: expected ntrip://USER@HOST:PORT/MOUNTPOINT "
                         "(list them with 'av4ev ntrip sourcetable HOST:PORT')", "url")
    if "/" in mount or any(c.isspace() or not c.isprintable() for c in mount):
        raise InputError(f"the mountpoint {mount!r} is not one name (no '/', spaces or control characters): "
                         "expected ntrip://USER@HOST:PORT/MOUNTPOINT", "url")
    return NtripUrl(host, port, mount, user, scheme.lower() == "ntrips", version)


_BASIC_TOKEN = re.compile(r"(?i)\b(basic)\s+[A-Za-z0-9+/=_-]{4,}")


def redact(text: str, secret: str | None, user: str = "") -> str:
    """``text`` with ``secret`` and its Basic-auth forms (``base64(secret)``, ``base64(user:secret)``, any
    ``Basic <token>`` a caster echoes back) replaced by ``***``."""
    text = _BASIC_TOKEN.sub(r"\1 ***", text)
    if not secret:
        return text
    for s in (secret, base64.b64encode(secret.encode()).decode(),
              base64.b64encode(f"{user}:{secret}".encode()).decode()):
        text = text.replace(s, "***")
    return text


@contextlib.contextmanager
def scrubbed_errors(secret: str | None, user: str = "") -> Iterator[None]:
    """The InputErrors and WorkFailed raised inside come out with their text :func:`redact`-ed: every message
    that may quote a caster (its status line, its refusal, its mountpoint names) passes here once."""
    try:
        yield
    except InputError as exc:
        raise InputError(redact(exc.detail, secret, user), exc.where) from None
    except WorkFailed as exc:
        raise WorkFailed(redact(str(exc), secret, user)) from None


# --- source table ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Mountpoint:
    """One ``STR`` line of a caster's source table (NTRIP 2 field order)."""

    name: str
    identifier: str
    format: str
    details: str
    nav_system: str
    country: str
    lat_deg: float | None
    lon_deg: float | None
    nmea: bool  # the caster wants GGA from the client (VRS / network RTK)
    fields: tuple[str, ...]  # every field after "STR"

    def distance_km(self, lat_deg: float, lon_deg: float) -> float | None:
        """Great-circle distance from (lat, lon) in km (pygnssutils' helper); None without a position."""
        if self.lat_deg is None or self.lon_deg is None:
            return None
        from pygnssutils.helpers import get_mp_distance

        d = get_mp_distance(lat_deg, lon_deg, list(self.fields))
        return None if d is None else float(d)


def _float(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if v == v and abs(v) != float("inf") else None


def parse_sourcetable(text: str) -> list[Mountpoint]:
    """The ``STR`` entries of a source table (other records and short lines are skipped)."""
    out: list[Mountpoint] = []
    for line in text.splitlines():
        parts = line.strip().split(";")
        if parts[0] != "STR" or len(parts) < 3:
            continue
        f = tuple(parts[1:]) + ("",) * max(0, 11 - len(parts[1:]))
        lat, lon = _float(f[8]), _float(f[9])
        if lat is not None and not -90 <= lat <= 90:
            lat = None
        if lon is not None:
            lon = ((lon + 180.0) % 360.0) - 180.0  # some casters give 0-360 east
        out.append(Mountpoint(f[0], f[1], f[2], f[3], f[5], f[7], lat, lon if lat is not None else None,
                              f[10].strip() == "1", f))
    return out


# --- HTTP -----------------------------------------------------------------------------------------

@dataclass
class _Response:
    status_line: str
    code: int
    headers: dict[str, str]
    body_start: bytes

    @property
    def is_stream(self) -> bool:
        return self.code == 200 and (self.status_line.upper().startswith("ICY")
                                     or self.headers.get("content-type", "").startswith("gnss/data")
                                     or ("content-type" not in self.headers
                                         and not self.status_line.upper().startswith("SOURCETABLE")))

    @property
    def is_table(self) -> bool:
        return self.status_line.upper().startswith("SOURCETABLE") or \
            self.headers.get("content-type", "").startswith("gnss/sourcetable")

    @property
    def chunked(self) -> bool:
        return "chunked" in self.headers.get("transfer-encoding", "").lower()

    def scrubbed(self, secret: str | None, user: str) -> _Response:
        """The answer with ``secret`` (and any Basic token) scrubbed from its status line and headers, as
        soon as it is read: a caster echoing the credentials never gets them into a message."""
        return _Response(redact(self.status_line, secret, user), self.code,
                         {k: redact(v, secret, user) for k, v in self.headers.items()}, self.body_start)


_SSL_NOISE = re.compile(r"^\[[A-Z0-9_: ]+\]\s*|\s*\(_ssl\.c:\d+\)$")
_CERT_NAME_MISMATCH = (62, 64)  # X509_V_ERR_HOSTNAME_MISMATCH, X509_V_ERR_IP_ADDRESS_MISMATCH
_CERT_DATES = (9, 10)  # X509_V_ERR_CERT_NOT_YET_VALID, X509_V_ERR_CERT_HAS_EXPIRED
_PLAIN_HINT = "is it a plain ntrip:// caster?"
_TLS_HINT = "is it a TLS (ntrips://) caster?"


def _tls_failure(exc: OSError, host: str, timeout_s: float) -> str:
    """One line on why the TLS handshake with the caster at ``host`` failed."""
    import os

    if isinstance(exc, ssl.SSLCertVerificationError):
        why = exc.verify_message or _SSL_NOISE.sub("", str(exc.strerror or exc))
        if exc.verify_code in _CERT_NAME_MISMATCH:
            return (f"the caster's TLS certificate is not trusted: it is not issued for {host!r} "
                    "(connect by the name the certificate was issued for)")
        if exc.verify_code in _CERT_DATES:
            return f"the caster's TLS certificate is not trusted: {why} (check the laptop's clock)"
        ca_file = os.environ.get("SSL_CERT_FILE")
        if ca_file and not os.path.isfile(ca_file):
            return f"the caster's TLS certificate is not trusted: {why}; SSL_CERT_FILE={ca_file} is not a file"
        return (f"the caster's TLS certificate is not trusted: {why} (if the caster's CA is your own, "
                "point SSL_CERT_FILE at a PEM file that holds it)")
    if isinstance(exc, TimeoutError):
        return f"no TLS handshake from the caster within {timeout_s:g} s ({_PLAIN_HINT})"
    if isinstance(exc, (ssl.SSLEOFError, ssl.SSLZeroReturnError, ConnectionResetError, BrokenPipeError)):
        return f"the caster closed the connection during the TLS handshake ({_PLAIN_HINT})"
    if isinstance(exc, ssl.SSLError):
        why = _SSL_NOISE.sub("", str(exc.strerror or exc.reason or exc)) or "unknown error"
        return f"the TLS handshake with the caster failed: {why} ({_PLAIN_HINT})"
    return f"the TLS handshake with the caster failed: {exc.strerror or exc}"


def _connect(host: str, port: int, tls: bool, timeout_s: float) -> socket.socket:
    """A socket connected to the caster, for ``tls`` wrapped in TLS and checked against the system's trust
    store (``ssl.create_default_context``: SSL_CERT_FILE / SSL_CERT_DIR name other CA files) and the host
    name. OSError if unreachable; ConnectionError with one line (no traceback text) if TLS fails."""
    sock = socket.create_connection((host, port), timeout=timeout_s)
    if not tls:
        return sock
    try:
        return ssl.create_default_context().wrap_socket(sock, server_hostname=host)
    except OSError as exc:  # ssl.SSLError is an OSError; so are a timeout and a reset mid-handshake
        msg = _tls_failure(exc, host, timeout_s)
    with contextlib.suppress(OSError):
        sock.close()
    raise ConnectionError(msg)


def _maybe_tls_port(exc: BaseException) -> bool:
    """A plain request's failure that a TLS server gives (it drops a request that is not a handshake)."""
    return isinstance(exc, (ConnectionResetError, BrokenPipeError)) or (type(exc) is ConnectionError
                                                                    and "without an answer" in str(exc))


def _looks_like_tls(resp: _Response) -> bool:
    """A TLS record (an alert or a handshake) where a plain client expected an HTTP status line."""
    head = resp.status_line.encode("latin-1", "replace")[:2]
    return len(head) == 2 and head[0] in (0x15, 0x16) and head[1] == 0x03


def _request(url: NtripUrl, path: str, password: str | None, gga: bytes | None) -> bytes:
    lines = [f"GET /{path} HTTP/{'1.1' if url.version == 2 else '1.0'}", f"Host: {format_host_port(url.host, url.port)}",
             f"User-Agent: {USER_AGENT}"]
    if url.version == 2:
        lines.append("Ntrip-Version: Ntrip/2.0")
        if gga:
            lines.append("Ntrip-GGA: " + gga.decode("ascii").strip())
    if url.user or password:
        cred = base64.b64encode(f"{url.user}:{password or ''}".encode()).decode()
        lines.append(f"Authorization: Basic {cred}")
    lines += ["Accept: */*", "Connection: close"]
    req = ("\r\n".join(lines) + "\r\n\r\n").encode()
    if url.version == 1 and gga:
        req += gga
    return req


def _read_response(sock: socket.socket) -> _Response:
    buf = b""
    while True:
        if buf.startswith(b"ICY 200 OK\r\n") and len(buf) >= 14 and buf[12:14] != b"\r\n":
            return _Response("ICY 200 OK", 200, {}, buf[12:])  # NTRIP 1 casters: no blank line
        end = buf.find(b"\r\n\r\n")
        if end >= 0:
            break
        if len(buf) > MAX_HEADER_BYTES:
            raise ConnectionError("the caster's answer has no end of header")
        data = sock.recv(4096)
        if not data:
            if buf:
                break
            raise ConnectionError("the caster closed the connection without an answer")
        buf += data
    head, body = (buf[:end], buf[end + 4:]) if end >= 0 else (buf, b"")
    lines = head.decode("latin-1").split("\r\n")
    parts = lines[0].split(" ", 2)
    code = int(parts[1]) if len(parts) > 1 and parts[1].isascii() and parts[1].isdigit() else 0
    headers = {}
    for ln in lines[1:]:
        k, sep, v = ln.partition(":")
        if sep:
            headers[k.strip().lower()] = v.strip()
    return _Response(lines[0].strip(), code, headers, body)


def _read_body(sock: socket.socket, start: bytes, limit: int = MAX_TABLE_BYTES,
               deadline_s: float = TABLE_DEADLINE_S) -> bytes:
    """The body so far and what comes, until ENDSOURCETABLE, the end of the stream, ``limit`` bytes or
    ``deadline_s`` seconds (a server trickling bytes, or streaming RTCM for ``GET /``, cannot hold us)."""
    body = start
    end = time.monotonic() + deadline_s
    while b"ENDSOURCETABLE" not in body and len(body) < limit and time.monotonic() < end:
        try:
            data = sock.recv(65536)
        except OSError:
            break
        if not data:
            break
        body += data
    return body


def fetch_sourcetable(host: str, port: int = DEFAULT_PORT, tls: bool = False, version: int = 2,
                      user: str = "", password: str | None = None,
                      timeout_s: float = CONNECT_TIMEOUT_S) -> list[Mountpoint]:
    """The caster's source table (``GET /``). InputError (``caster``) if it cannot be reached or answers
    with something else; WorkFailed if it refuses the credentials. The password never appears in the
    errors nor in the table (:func:`redact`), whatever the caster echoes."""
    with scrubbed_errors(password, user):
        return _fetch_sourcetable(host, port, tls, version, user, password, timeout_s)


def _fetch_sourcetable(host: str, port: int, tls: bool, version: int, user: str, password: str | None,
                       timeout_s: float) -> list[Mountpoint]:
    url = NtripUrl(host, port, "", user, tls, version)
    where = format_host_port(host, port)
    try:
        sock = _connect(host, port, tls, timeout_s)
    except OSError as exc:
        raise InputError(f"cannot connect to the caster at {where}: {exc.strerror or exc}", "caster") from None
    try:
        sock.sendall(_request(url, "", password, None))
        resp = _read_response(sock).scrubbed(password, user)
        body = _read_body(sock, resp.body_start)
    except OSError as exc:
        hint = f" ({_TLS_HINT})" if not tls and _maybe_tls_port(exc) else ""
        raise InputError(f"the caster at {where} did not answer: {exc.strerror or exc}{hint}", "caster") from None
    finally:
        with contextlib.suppress(OSError):
            sock.close()
    if resp.code in (401, 403):
        raise WorkFailed(f"the caster at {where} refused: {resp.status_line}")
    if not tls and _looks_like_tls(resp):
        raise InputError(f"the caster at {where} answered in TLS ({_TLS_HINT})", "caster")
    if resp.chunked:
        body = _dechunk(body)[0]
    if not resp.is_table and b"STR;" not in body:
        raise InputError(f"the caster at {where} sent no source table: {resp.status_line!r}", "caster")
    return parse_sourcetable(redact(body.decode("utf-8", "replace"), password, user))


def _dechunk(data: bytes) -> tuple[bytes, bytes]:
    """HTTP chunked transfer coding: (the payload of the complete chunks, the incomplete rest)."""
    out = bytearray()
    pos = 0
    while True:
        eol = data.find(b"\r\n", pos)
        if eol < 0:
            return bytes(out), data[pos:]
        size_text = data[pos:eol].split(b";")[0].strip()
        try:
            size = int(size_text, 16)
        except ValueError:
            raise ConnectionError("bad chunked encoding from the caster") from None
        if size == 0:
            return bytes(out), b""
        if len(data) < eol + 2 + size + 2:
            return bytes(out), data[pos:]
        out += data[eol + 2:eol + 2 + size]
        pos = eol + 2 + size + 2


# --- the stream -----------------------------------------------------------------------------------

@dataclass
class NtripStats:
    """Counters of the correction stream (read under the client's lock through ``snapshot``); the frames
    are the framer's (:class:`av4ev_cli.gnss.rtcm.FramingStats`, kept across reconnects)."""

    bytes_in: int = 0  # RTCM stream bytes received (after HTTP framing)
    framing: FramingStats = field(default_factory=FramingStats)  # every good frame is forwarded
    bytes_out: int = 0
    write_errors: int = 0
    gga_sent: int = 0
    connects: int = 0
    started_mono: float = field(default_factory=time.monotonic)
    rate_window: deque[tuple[float, int]] = field(default_factory=deque)


class _Dropped(Exception):
    """The stream ended or went silent: reconnect."""


class _SocketStream(ChunkedStream):
    """The ``read(n)`` pyrtcm's reader calls: blocks until n bytes, checking stop and GGA while waiting."""

    def __init__(self, client: NtripClient, sock: socket.socket, start: bytes, chunked: bool) -> None:
        super().__init__(client._stop)
        self.c, self.sock, self.chunked = client, sock, chunked
        self.raw = b""
        self.last_data_mono = time.monotonic()
        self.buf += self._payload(start)

    def _payload(self, data: bytes) -> bytes:
        if self.chunked:
            payload, self.raw = _dechunk(self.raw + data)
        else:
            payload = data
        self.c._received(len(payload))
        return payload

    def _chunk(self) -> bytes:
        self.c._maybe_send_gga(self.sock)
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            if time.monotonic() - self.last_data_mono > self.c.idle_timeout_s:
                raise _Dropped(f"no data for {self.c.idle_timeout_s:g} s") from None
            return b""
        except OSError as exc:
            raise _Dropped(str(exc)) from None
        if not data:
            raise _Dropped("the caster closed the stream")
        self.last_data_mono = time.monotonic()
        return self._payload(data)


class NtripClient:
    """Corrections from ``url`` to ``output``; ``start()`` connects (errors raise there), then a thread streams.

    ``position`` returns the latest fix (or None) for the GGA sent to the caster when the mountpoint
    wants it (``send_gga`` None: as the source table says; True/False to force). ``events()`` drains
    what the user should hear (drops, reconnects); ``snapshot()`` gives the counters.
    """

    def __init__(self, url: NtripUrl, password: str | None, output: Writable,
                 position: Callable[[], Fix | None] = lambda: None, gga_interval_s: float = GGA_INTERVAL_S,
                 send_gga: bool | None = None, idle_timeout_s: float = IDLE_TIMEOUT_S,
                 backoff_s: tuple[float, ...] = BACKOFF_S) -> None:
        if not gga_interval_s > 0:
            raise InputError(f"must be > 0, got {gga_interval_s}", "gga_interval_s")
        self.url, self._password, self.output = url, password, output
        self.position, self.gga_interval_s, self.send_gga = position, gga_interval_s, send_gga
        self.idle_timeout_s, self.backoff_s = idle_timeout_s, backoff_s
        self.stats = NtripStats()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._events: queue.Queue[SourceEvent] = queue.Queue()
        self._thread: threading.Thread | None = None
        self._last_gga = -1e18
        self.gga_wanted = bool(send_gga)

    @property
    def label(self) -> str:
        return self.url.label

    # --- connecting ---
    def _gga_now(self) -> bytes | None:
        fix = self.position()
        if fix is None or not fix.has_position:
            return None
        from av4ev_cli.gnss.nmea_write import gga

        assert fix.lat_deg is not None and fix.lon_deg is not None
        text = gga(dt.datetime.now(dt.UTC), fix.lat_deg, fix.lon_deg, fix.alt_m or 0.0, fix.quality,
                   fix.sats if fix.sats is not None else 12, fix.hdop if fix.hdop is not None else 1.0, talker="GP")
        return (text + "\r\n").encode("ascii")

    def _open(self) -> tuple[socket.socket, _Response]:
        """Connect and ask for the mountpoint; OSError/ConnectionError if the caster cannot be reached."""
        sock = _connect(self.url.host, self.url.port, self.url.tls, CONNECT_TIMEOUT_S)
        try:
            gga = self._gga_now() if self.gga_wanted else None
            sock.sendall(_request(self.url, self.url.mountpoint, self._password, gga))
            if gga:
                self._last_gga = time.monotonic()
                with self._lock:
                    self.stats.gga_sent += 1
            resp = _read_response(sock).scrubbed(self._password, self.url.user)
            if not self.url.tls and _looks_like_tls(resp):
                raise ConnectionError(f"the caster answered in TLS ({_TLS_HINT})")
        except BaseException as exc:
            with contextlib.suppress(OSError):
                sock.close()
            if not self.url.tls and _maybe_tls_port(exc):
                raise ConnectionError(f"{getattr(exc, 'strerror', None) or exc} ({_TLS_HINT})") from None
            raise
        return sock, resp

    def _refusal(self, sock: socket.socket, resp: _Response) -> Exception:
        """The error for an answer that is not a stream (the socket is closed); the caller scrubs its text."""
        try:
            sock.settimeout(1.0)  # a caster that keeps a refused connection open must not hold us long
            if resp.code in (401, 403):
                said = _read_body(sock, resp.body_start, 2048).decode("utf-8", "replace").strip()
                answer = resp.status_line + (f" ({' '.join(said.split())[:200]})" if said else "")
                return WorkFailed(f"the caster at {self._where} refused user {self.url.user!r}: {answer}")
            if resp.is_table:
                body = _read_body(sock, resp.body_start)
                table = parse_sourcetable((_dechunk(body)[0] if resp.chunked else body).decode("utf-8", "replace"))
            elif resp.code == 404:
                table = fetch_sourcetable(self.url.host, self.url.port, self.url.tls, self.url.version,
                                          self.url.user, self._password)
            else:
                return self._other_answer(sock, resp)
        finally:
            with contextlib.suppress(OSError):
                sock.close()
        names = ", ".join(m.name for m in table) or "none"
        if any(m.name == self.url.mountpoint for m in table):
            return WorkFailed(f"the caster at {self._where} lists {self.url.mountpoint!r} but answered with its "
                              f"source table: the mountpoint is offline, or user {self.url.user!r} may not use it")
        return InputError(f"no mountpoint {self.url.mountpoint!r} at {self._where}; its source table has: {names}",
                          "mountpoint")

    def _other_answer(self, sock: socket.socket, resp: _Response) -> Exception:
        """The error for an answer that is neither a stream, a refusal of the credentials nor a source table."""
        said = _read_body(sock, resp.body_start, 2048).decode("utf-8", "replace") if resp.code == 400 else ""
        hint = f" ({_TLS_HINT})" if not self.url.tls and re.search(r"https|ssl|tls", said, re.I) else ""
        if 200 <= resp.code < 300:  # an answer, but no NTRIP stream: a web server, not a caster
            return InputError(f"the server at {self._where} answered {resp.status_line!r} without an NTRIP stream "
                              "(gnss/data or ICY 200): is it an NTRIP caster, and the port its NTRIP port?", "url")
        return WorkFailed(f"the caster at {self._where} answered {resp.status_line!r}{hint}")

    @property
    def _where(self) -> str:
        return f"{self.url.host}:{self.url.port}"

    def _mount_wants_gga(self) -> bool:
        if self.send_gga is not None:
            return self.send_gga
        try:
            table = fetch_sourcetable(self.url.host, self.url.port, self.url.tls, self.url.version,
                                      self.url.user, self._password)
        except (InputError, WorkFailed):
            return True  # cannot tell: sending GGA does no harm to a single-base mountpoint
        mp = next((m for m in table if m.name == self.url.mountpoint), None)
        return True if mp is None else mp.nmea

    def start(self) -> None:
        """Connect once (InputError: unreachable, wrong mountpoint; WorkFailed: refused), then stream. No error
        holds the password or a Basic token, whatever the caster echoes (:func:`scrubbed_errors`)."""
        with scrubbed_errors(self._password, self.url.user):
            self.gga_wanted = self._mount_wants_gga()
            try:
                sock, resp = self._open()
            except (InputError, WorkFailed):
                raise
            except Exception as exc:  # noqa: BLE001 - unreachable (OSError), or an answer that makes no sense
                raise InputError(f"cannot connect to the caster at {self._where}: {str(exc) or type(exc).__name__}",
                                 "url") from None
            if not resp.is_stream:
                raise self._refusal(sock, resp)
        with self._lock:
            self.stats.connects += 1
        self._thread = threading.Thread(target=self._run, args=(sock, resp), name="ntrip", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def __enter__(self) -> NtripClient:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- streaming (thread) ---
    def _event(self, kind: str, message: str) -> None:
        self._events.put(SourceEvent(kind, redact(message, self._password, self.url.user)))

    def events(self) -> list[SourceEvent]:
        out = []
        while True:
            try:
                out.append(self._events.get_nowait())
            except queue.Empty:
                return out

    def _run(self, sock: socket.socket, resp: _Response) -> None:
        failures = 0
        while not self._stop.is_set():
            got = self.stats.framing.good_frames
            try:
                self._stream(sock, resp)
                return  # stopped
            except StreamStopped:
                return
            except _Dropped as exc:
                why = str(exc)
            except Exception as exc:  # noqa: BLE001 - never let the stream thread die silently
                why = f"{type(exc).__name__}: {exc}"
            finally:
                with contextlib.suppress(OSError):
                    sock.close()
            if self.stats.framing.good_frames > got:
                failures = 0
            self._event("disconnected", f"NTRIP {self.url.label} lost ({why}); reconnecting")
            attempts = 0
            said = ""
            while not self._stop.is_set():
                if self._stop.wait(self.backoff_s[min(failures + attempts, len(self.backoff_s) - 1)]):
                    return
                attempts += 1
                try:
                    sock, resp = self._open()
                except Exception as exc:  # noqa: BLE001 - unreachable, refused, or an answer that makes no sense
                    why = redact(str(exc), self._password, self.url.user) or type(exc).__name__
                    if why != said:  # say each new reason once (a certificate gone bad, the network down)
                        said = why
                        self._event("note", f"NTRIP {self.url.label}: {why}; retrying")
                    continue
                if resp.is_stream:
                    break
                with contextlib.suppress(OSError):
                    sock.close()
                self._event("note", f"NTRIP caster answered {resp.status_line!r}; retrying")
            else:
                return
            failures += 1
            with self._lock:
                self.stats.connects += 1
            self._event("reconnected", f"NTRIP {self.url.label} back after {attempts} attempt(s)")

    def _stream(self, sock: socket.socket, resp: _Response) -> None:
        sock.settimeout(POLL_S)
        stream = _SocketStream(self, sock, resp.body_start, resp.chunked)
        # the project's one RTCM framing and counter (gnss/rtcm.py, pyrtcm's reader and CRC-24Q): a frame with
        # a good CRC goes on even when pyrtcm cannot decode its payload (the receiver can)
        framer = RtcmFramer(stream, stats=self.stats.framing, lock=self._lock)
        while not self._stop.is_set():
            frame = framer.read()
            if frame is None:
                raise _Dropped("the caster closed the stream")
            if frame.crc_ok:
                self._forward(frame.raw)

    def _received(self, n: int) -> None:
        now = time.monotonic()
        with self._lock:
            self.stats.bytes_in += n
            w = self.stats.rate_window
            w.append((now, n))
            while w and now - w[0][0] > 5.0:
                w.popleft()

    def _forward(self, raw: bytes) -> None:
        try:
            self.output.write(raw)
            flush = getattr(self.output, "flush", None)
            if flush is not None:
                flush()
            ok = True
        except Exception:  # noqa: BLE001 - a port gone (pyserial's SerialException, OSError): counted
            ok = False
        with self._lock:
            if ok:
                self.stats.bytes_out += len(raw)
            else:
                self.stats.write_errors += 1

    def _maybe_send_gga(self, sock: socket.socket) -> None:
        if not self.gga_wanted or time.monotonic() - self._last_gga < self.gga_interval_s:
            return
        gga = self._gga_now()
        if gga is None:
            return
        self._last_gga = time.monotonic()
        try:
            sock.sendall(gga)
        except OSError as exc:
            raise _Dropped(f"cannot send GGA: {exc}") from None
        with self._lock:
            self.stats.gga_sent += 1

    # --- reporting ---
    def snapshot(self) -> dict[str, Any]:
        """The counters as the ``ntrip`` object of ``--json``."""
        now = time.monotonic()
        with self._lock:
            s, f = self.stats, self.stats.framing
            w = s.rate_window
            span = max(1.0, min(5.0, now - s.started_mono))
            rate = sum(n for t, n in w if now - t <= 5.0) / span
            return {"source": self.url.label, "connected_times": s.connects, "bytes_received": s.bytes_in,
                    "bytes_per_s": round(rate, 1), "frames": f.good_frames, "by_type": dict(sorted(f.by_type.items())),
                    "bad_crc_frames": f.bad_crc_frames, "framing_errors": f.framing_errors,
                    "dropped_bytes": f.dropped_bytes, "bytes_forwarded": s.bytes_out, "write_errors": s.write_errors,
                    "gga_sent": s.gga_sent, "gga_wanted": self.gga_wanted,
                    "correction_age_s": None if f.last_frame_mono is None else round(now - f.last_frame_mono, 2)}


class SharedPort:
    """The receiver's serial port as the corrections' output while its reader reads NMEA from it.

    The reader attaches every port it opens (again after an unplug, or another reader later: the
    preflight's, then the drive's), so the corrections go to the port in use. While none is open
    (not yet, or closed between two readers) whole frames are held, the newest ``HOLD_BYTES`` of
    them, and written when a port is attached: a receiver uses corrections seconds old.
    """

    HOLD_BYTES = 16384

    def __init__(self) -> None:
        self.port: Any = None
        self._held: deque[bytes] = deque()
        self._held_bytes = 0
        self.held_dropped = 0  # frames thrown away while no port was open (the oldest first)
        self._lock = threading.Lock()

    def attach(self, port: Any) -> Any:
        """Use ``port`` from now on, after the frames held for it; returns it (``opener=lambda: shared.attach(open())``).

        The held frames go first and whole: writes wait on the same lock, so frames stay in order."""
        with self._lock:
            self.port = port
            held, self._held, self._held_bytes = list(self._held), deque(), 0
            for frame in held:
                try:
                    port.write(frame)
                except Exception:  # noqa: BLE001 - the new port failing at once: its reader will see it
                    break
        return port

    def write(self, data: bytes) -> int:
        with self._lock:
            port = self.port
            if port is None or not getattr(port, "is_open", True):
                self._held.append(bytes(data))
                self._held_bytes += len(data)
                while self._held_bytes > self.HOLD_BYTES and len(self._held) > 1:
                    self._held_bytes -= len(self._held.popleft())
                    self.held_dropped += 1
                return len(data)
            return int(port.write(data) or 0)

    def flush(self) -> None:
        with self._lock:
            port = self.port
            if port is not None and getattr(port, "is_open", True):
                port.flush()
