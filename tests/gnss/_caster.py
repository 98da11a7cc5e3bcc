"""A small NTRIP caster on 127.0.0.1 for the tests: serves a real RTCM capture, checks Basic auth,
answers a wrong mountpoint with its source table (v1) or 404 (v2), and records the GGA it receives.
It can also misbehave: answer every request with a given text (echoing the Authorization header it got,
as a careless caster's error page does), or list mountpoints with any names."""

from __future__ import annotations

import base64
import contextlib
import socket
import socketserver
import threading
import time

TABLE = ("STR;VRS1;Purdue VRS;RTCM 3.2;1005(10),1077(1);2;GPS+GLO;NET;USA;40.43;-86.92;1;1;av4ev-test;none;B;N;9600;\r\n"
         "STR;BASE2;Single base;RTCM 3.3;1005(10),1087(1);2;GPS;SB;USA;41.00;-87.50;0;0;av4ev-test;none;B;N;9600;\r\n"
         "ENDSOURCETABLE\r\n")


class Caster:
    """``Caster(data, user, password)``; ``.port``; ``.gga`` (lines received); ``stop()`` / ``restart()``.

    Each stream sends ``data`` in ``chunk``-byte pieces, then waits ``hold_s`` (reading GGA) and
    closes (``hold_s`` None: keeps the stream open until the caster stops). ``table``: the source
    table's text. ``answer``: once ``answer_after`` streams were served, every request gets these bytes
    (``{auth}`` replaced by the request's Authorization header) and the connection closes.
    """

    def __init__(self, data: bytes, user: str = "kart", password: str = "s3cret-Pw", chunk: int = 200,
                 hold_s: float | None = None, chunked: bool = False, port: int = 0, pause_s: float = 0.005,
                 table: str = TABLE, answer: bytes | None = None, answer_after: int = 0) -> None:
        self.data, self.user, self.password, self.chunk = data, user, password, chunk
        self.hold_s, self.chunked, self.pause_s = hold_s, chunked, pause_s
        self.table, self.answer, self.answer_after = table, answer, answer_after
        self.gga: list[str] = []
        self.requests: list[str] = []
        self.streams = 0
        self._stop = threading.Event()
        self._start(port)

    def _start(self, port: int) -> None:
        caster = self

        class Handler(socketserver.BaseRequestHandler):
            def handle(self) -> None:
                caster._handle(self.request)

        socketserver.ThreadingTCPServer.allow_reuse_address = True
        self.server = socketserver.ThreadingTCPServer(("127.0.0.1", port), Handler)
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        self._stop.clear()
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.05},
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.server.shutdown()
        self.server.server_close()

    def restart(self, down_s: float = 0.3) -> None:
        self.stop()
        time.sleep(down_s)
        self._start(self.port)

    def _record_gga(self, text: str) -> None:
        for line in text.replace("\r", "\n").split("\n"):
            if line.startswith("$") and line[3:6] == "GGA":
                self.gga.append(line)

    def _handle(self, sock: socket.socket) -> None:
        sock.settimeout(0.1)
        buf = b""
        t0 = time.monotonic()
        while b"\r\n\r\n" not in buf and time.monotonic() - t0 < 3:
            with contextlib.suppress(TimeoutError):
                data = sock.recv(4096)
                if not data:
                    return
                buf += data
        head, _, rest = buf.partition(b"\r\n\r\n")
        text = head.decode("latin-1")
        self.requests.append(text)
        lines = text.split("\r\n")
        path = lines[0].split(" ")[1].lstrip("/") if len(lines[0].split(" ")) > 1 else ""
        v2 = any(ln.lower().startswith("ntrip-version: ntrip/2") for ln in lines)
        headers = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
        if "ntrip-gga" in headers:
            self._record_gga(headers["ntrip-gga"])
        self._record_gga(rest.decode("latin-1"))
        if self.answer is not None and self.streams >= self.answer_after:
            sock.sendall(self.answer.replace(b"{auth}", headers.get("authorization", "").encode("latin-1")))
            return
        table = self.table.encode()
        if path == "":
            if v2:
                sock.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: gnss/sourcetable\r\nContent-Length: "
                             + str(len(table)).encode() + b"\r\n\r\n" + table)
            else:
                sock.sendall(b"SOURCETABLE 200 OK\r\nContent-Type: text/plain\r\n\r\n" + table)
            return
        if path not in {ln.split(";")[1] for ln in self.table.splitlines() if ln.startswith("STR;")}:
            if v2:
                sock.sendall(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n")
            else:
                sock.sendall(b"SOURCETABLE 200 OK\r\n\r\n" + table)
            return
        want = "Basic " + base64.b64encode(f"{self.user}:{self.password}".encode()).decode()
        if headers.get("authorization") != want:
            sock.sendall(b"HTTP/1.1 401 Unauthorized\r\nContent-Type: text/plain\r\n\r\nbad user or password\r\n")
            return
        self.streams += 1
        if v2:
            sock.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: gnss/data\r\n"
                         + (b"Transfer-Encoding: chunked\r\n" if self.chunked else b"") + b"\r\n")
        else:
            sock.sendall(b"ICY 200 OK\r\n")
        try:
            for i in range(0, len(self.data), self.chunk):
                piece = self.data[i:i + self.chunk]
                sock.sendall(b"%x\r\n%s\r\n" % (len(piece), piece) if self.chunked else piece)
                time.sleep(self.pause_s)
            end = None if self.hold_s is None else time.monotonic() + self.hold_s
            while not self._stop.is_set() and (end is None or time.monotonic() < end):
                try:
                    data = sock.recv(4096)
                except TimeoutError:
                    continue
                if not data:
                    return
                self._record_gga(data.decode("latin-1"))
        except OSError:
            return
