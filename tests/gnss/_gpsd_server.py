"""THE gpsd of the tests: a small server on 127.0.0.1 speaking gpsd's JSON protocol (gpsd_json(5)) as
gpsd 3.22 (Debian 12) does.

What a client sees, as from the real gpsd fed by gpsfake:

1. on connect, before any request, ``{"class":"VERSION","release":"3.22","rev":"3.22","proto_major":3,
   "proto_minor":14}``;
2. its ``?WATCH={...}`` line answered with DEVICES, WATCH (every watch attribute, as 3.22 echoes them)
   and DEVICE; a WATCH that is not a JSON object of gpsd's documented WATCH attributes gets
   ``{"class":"ERROR","message":"Invalid WATCH: ..."}`` and nothing else, as a strict gpsd would;
3. then the session's epochs: the report lines the test scripted (:func:`tpv`, :func:`sky`, :func:`gst`,
   :func:`att` -- ATT only when a test adds it, as gpsd sends ATT only for a receiver with a heading),
   CR-LF ended, with field names and classes as gpsd 3.22 writes them.

Behaviours: one session per client connection, in order; after a session's last epoch the server waits
``hold_s`` and hangs up (gpsd restarting, to a client). A session may be endless (a generator of epochs:
a receiver streaming until the test calls :meth:`GpsdServer.close`). ``close_at_once``: a gpsd that
sends VERSION and the session's lines and hangs up at once, never reading the WATCH (sessions may be
endless too: ``itertools.repeat([b"not json\\r\\n"])``).
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Iterable

DEVICE_PATH = "/dev/ttyACM0"
# gpsd_json(5), "?WATCH": the attributes a WATCH object may carry
WATCH_ATTRS = {"class", "enable", "json", "nmea", "raw", "scaled", "split24", "pps", "device", "remote", "timing"}


def line(obj: dict) -> bytes:
    """One gpsd report line (CR-LF ended, as gpsd sends them; compact, as gpsd writes JSON)."""
    return json.dumps(obj, allow_nan=True, separators=(",", ":")).encode() + b"\r\n"


VERSION = line({"class": "VERSION", "release": "3.22", "rev": "3.22", "proto_major": 3, "proto_minor": 14})
_DEVICE = {"class": "DEVICE", "path": DEVICE_PATH, "driver": "NMEA0183", "activated": "2024-06-01T12:00:00.000Z",
           "native": 0, "bps": 115200, "parity": "N", "stopbits": 1, "cycle": 1.00}
DEVICES = line({"class": "DEVICES", "devices": [_DEVICE]})
DEVICE = line(_DEVICE)
WATCH_ECHO = line({"class": "WATCH", "enable": True, "json": True, "nmea": False, "raw": 0, "scaled": False,
                   "timing": False, "split24": False, "pps": False})


def iso(t_s: float) -> str:
    """UNIX seconds -> gpsd's ISO 8601 UTC time with milliseconds."""
    whole = math.floor(t_s)
    ms = round((t_s - whole) * 1000)
    if ms == 1000:
        whole, ms = whole + 1, 0
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(whole)) + f".{ms:03d}Z"


def tpv(t_s: float | None, lat: float | None, lon: float | None, speed: float | None = 3.0,
        track: float | None = 30.0, *, status: int = 3, mode: int = 3, alt_hae_m: float | None = 180.0,
        eph: float | None = 0.02, **extra: object) -> bytes:
    """A TPV report as gpsd 3.22 writes it (``status`` 3: RTK fixed, 4: RTK float, 2: DGPS; ``mode`` 3:
    3D); a field given as None is left out (gpsd leaves out what it does not know). ``extra``:
    more fields, e.g. ``dgpsAge``."""
    fields: dict = {"class": "TPV", "device": DEVICE_PATH, "status": status, "mode": mode}
    if t_s is not None:
        fields.update({"time": iso(t_s), "ept": 0.005})
    known = {"lat": lat, "lon": lon, "altHAE": alt_hae_m,
             "altMSL": alt_hae_m + 34.0 if alt_hae_m is not None else None, "track": track, "speed": speed,
             "eph": eph}
    fields.update({k: v for k, v in known.items() if v is not None})
    fields.update(extra)
    return line(fields)


def sky(hdop: float = 0.6, used: int = 17, visible: int | None = None) -> bytes:
    """A SKY report: DOPs, ``nSat``/``uSat`` and the satellite list (the first ``used`` marked used)."""
    n = max(used, visible or used)
    sats = [{"PRN": i + 1, "el": 10.0 + 3 * i % 80, "az": 20.0 * i % 360, "ss": 35.0, "used": i < used,
             "gnssid": 0, "svid": i + 1} for i in range(n)]
    return line({"class": "SKY", "device": DEVICE_PATH, "hdop": hdop, "pdop": round(hdop * 1.8, 2), "nSat": n,
                 "uSat": used, "satellites": sats})


def gst(t_s: float | None, sd_lat_m: float, sd_lon_m: float, sd_alt_m: float = 0.03) -> bytes:
    """A GST report (the receiver's error statistics, from its $xxGST) as gpsd 3.22 writes it: 1-sigma
    errors in metres; ``t_s`` None leaves the time out (gpsd's first GST of a session has none)."""
    fields: dict = {"class": "GST", "device": DEVICE_PATH}
    if t_s is not None:
        fields["time"] = iso(t_s)
    rms = math.hypot(sd_lat_m, sd_lon_m)
    fields.update({"rms": round(rms, 3), "major": max(sd_lat_m, sd_lon_m), "minor": min(sd_lat_m, sd_lon_m),
                   "orient": 0.0, "lat": sd_lat_m, "lon": sd_lon_m, "alt": sd_alt_m})
    return line(fields)


def att(t_s: float | None, heading: object, **extra: object) -> bytes:
    """An ATT report with a true ``heading`` (degrees; any JSON value, for the bad-report tests). gpsd 3.22
    makes it from ``$xxHDT`` with no time: ``t_s`` None leaves the time out."""
    fields: dict = {"class": "ATT", "device": DEVICE_PATH}
    if t_s is not None:
        fields["time"] = iso(t_s)
    fields["heading"] = heading
    fields.update(extra)
    return line(fields)


class GpsdServer:
    """``GpsdServer(sessions, period_s, piece, hold_s, close_at_once)``; ``.port``, ``.address``;
    ``.watch_requests`` and ``.watch_ok`` (one per session that read its request); ``close()``.

    ``sessions`` holds one iterable of epochs per client connection; an epoch is the bytes sent together
    (e.g. a TPV line and an ATT line). After each epoch the server waits ``period_s`` (0.1 s is a
    10 Hz receiver); ``piece`` cuts every epoch into pieces of that many bytes, sent one by one.
    """

    def __init__(self, sessions: Iterable[Iterable[bytes]], period_s: float = 0.0, piece: int = 0,
                 hold_s: float = 0.2, close_at_once: bool = False) -> None:
        self.sessions, self.period_s, self.piece, self.hold_s = sessions, period_s, piece, hold_s
        self.close_at_once = close_at_once
        self.watch_requests: list[bytes] = []
        self.watch_ok: list[bool] = []
        self._stop = threading.Event()
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.address = f"127.0.0.1:{self.port}"
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    @staticmethod
    def _check_watch(req: bytes) -> str | None:
        """Why gpsd would refuse this request line, or None when it is a good ?WATCH."""
        text = req.strip().decode("ascii", "replace")
        if not text.startswith("?WATCH="):
            return "not a ?WATCH= request"
        try:
            obj = json.loads(text[len("?WATCH="):].rstrip(";"))
        except ValueError:
            return "JSON parse error"
        if not isinstance(obj, dict):
            return "not a JSON object"
        unknown = set(obj) - WATCH_ATTRS
        if unknown:
            return f"unknown attribute {sorted(unknown)[0]}"
        return None

    def _serve(self) -> None:
        for epochs in self.sessions:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(5)
                try:
                    conn.sendall(VERSION)
                    if self.close_at_once:
                        conn.sendall(b"".join(epochs))
                        continue
                    if self._answer_watch(conn):
                        self._stream(conn, epochs)
                    self._stop.wait(self.hold_s)
                except OSError:  # the client went away
                    continue
            if self._stop.is_set():
                return

    def _answer_watch(self, conn: socket.socket) -> bool:
        """Read the client's request line; DEVICES + WATCH + DEVICE for a good ?WATCH (True), ERROR else."""
        req = b""
        while b"\n" not in req:
            got = conn.recv(1024)
            if not got:
                break
            req += got
        self.watch_requests.append(req)
        why = self._check_watch(req)
        self.watch_ok.append(why is None)
        if why is not None:
            conn.sendall(line({"class": "ERROR", "message": f"Invalid WATCH: {why}"}))
            return False
        conn.sendall(DEVICES + WATCH_ECHO + DEVICE)
        return True

    def _stream(self, conn: socket.socket, epochs: Iterable[bytes]) -> None:
        for epoch in epochs:
            if self._stop.is_set():
                return
            step = self.piece or len(epoch) or 1
            for i in range(0, len(epoch), step):
                conn.sendall(epoch[i:i + step])
            if self.period_s:
                self._stop.wait(self.period_s)

    def close(self) -> None:
        """Stop serving: an endless session ends, the listening socket closes."""
        self._stop.set()
        self.sock.close()
