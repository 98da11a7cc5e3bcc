"""A small gpsd on 127.0.0.1 for the tests, speaking gpsd's JSON protocol (gpsd_json(5)).

On connect it sends VERSION (as gpsd does, before any request), then reads one ``?WATCH=...`` line.
A WATCH that is not a JSON object of gpsd's documented WATCH attributes gets
``{"class":"ERROR","message":"Invalid WATCH: ..."}`` and nothing else, as a strict gpsd would;
a good one gets DEVICES + WATCH and then the session's epochs (TPV, SKY, ATT ... lines).
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time

# gpsd_json(5), "?WATCH": the attributes a WATCH object may carry
WATCH_ATTRS = {"class", "enable", "json", "nmea", "raw", "scaled", "split24", "pps", "device", "remote", "timing"}
VERSION = b'{"class":"VERSION","release":"3.25","rev":"3.25","proto_major":3,"proto_minor":15}\r\n'
DEVICES = b'{"class":"DEVICES","devices":[{"class":"DEVICE","path":"/dev/ttyACM0","driver":"NMEA0183"}]}\r\n'


def line(obj: dict) -> bytes:
    """One gpsd report line (CR-LF ended, as gpsd sends them)."""
    return json.dumps(obj, allow_nan=True).encode() + b"\r\n"


def iso(t_s: float) -> str:
    """UNIX seconds -> gpsd's ISO 8601 UTC time with milliseconds."""
    whole = math.floor(t_s)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(whole)) + f".{round((t_s - whole) * 1000):03d}Z"


def tpv(t_s: float, lat: float, lon: float, speed: float = 3.0, track: float = 30.0) -> bytes:
    return line({"class": "TPV", "device": "/dev/ttyACM0", "mode": 3, "status": 3, "time": iso(t_s), "lat": lat,
                 "lon": lon, "altHAE": 180.0, "speed": speed, "track": track, "eph": 0.02})


def att(t_s: float, heading: object, **extra: object) -> bytes:
    return line({"class": "ATT", "device": "/dev/ttyACM0", "time": iso(t_s), "heading": heading, **extra})


class GpsdServer:
    """``GpsdServer(sessions, period_s, piece)``; ``.port``; ``.watch_requests``; ``.watch_ok``; ``close()``.

    ``sessions`` holds one list of epochs per client connection; an epoch is the bytes sent together
    (e.g. a TPV line and an ATT line). After each epoch the server waits ``period_s`` (0.1 s is a
    10 Hz receiver); ``piece`` cuts every epoch into pieces of that many bytes, sent one by one.
    After the last epoch it waits ``hold_s`` and closes the connection (gpsd restarting, to a client).
    """

    def __init__(self, sessions: list[list[bytes]], period_s: float = 0.0, piece: int = 0,
                 hold_s: float = 0.2) -> None:
        self.sessions, self.period_s, self.piece, self.hold_s = sessions, period_s, piece, hold_s
        self.watch_requests: list[bytes] = []
        self.watch_ok: list[bool] = []
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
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
                        time.sleep(self.hold_s)
                        continue
                    conn.sendall(DEVICES + line({"class": "WATCH", "enable": True, "json": True}))
                    for epoch in epochs:
                        step = self.piece or len(epoch) or 1
                        for i in range(0, len(epoch), step):
                            conn.sendall(epoch[i:i + step])
                        if self.period_s:
                            time.sleep(self.period_s)
                    time.sleep(self.hold_s)
                except OSError:  # the client went away
                    continue

    def close(self) -> None:
        self.sock.close()
