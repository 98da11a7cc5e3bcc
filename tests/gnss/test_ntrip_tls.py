"""``ntrips://``: the NTRIP client over TLS against a local TLS caster (tests/gnss/_caster.py behind
``ssl``) serving the real RTCM captures, with the throwaway CA of tests/data/tls/ (README there).

The client is not told about the test CA in code: the tests set ``SSL_CERT_FILE``, which the default
SSL context reads, exactly as a user does for a caster with a private CA.
"""

from __future__ import annotations

import contextlib
import io
import socket
import ssl
import threading
import time
from pathlib import Path

import pytest
from _caster import Caster
from test_ntrip import FIX, PW, good_frames, rtcm

from av4ev_cli.errors import ExitStatus, InputError, WorkFailed
from av4ev_cli.gnss import ntrip

TLS_DIR = Path(__file__).resolve().parents[1] / "data" / "tls"
CA = TLS_DIR / "ca.pem"


class TlsCaster(Caster):
    """The test caster behind TLS: ``cert`` is ``server`` (127.0.0.1 and localhost), ``other-host``
    (caster.invalid only) or ``expired``. Failed handshakes are kept in ``handshake_errors``."""

    def __init__(self, data: bytes, cert: str = "server", **kw) -> None:
        self.ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
        self.ctx.load_cert_chain(TLS_DIR / f"{cert}.pem", TLS_DIR / f"{cert}.key")
        self.handshake_errors: list[str] = []
        self.tls_streams: list[str] = []  # the TLS version of each accepted connection
        super().__init__(data, **kw)

    def _handle(self, sock: socket.socket) -> None:
        sock.settimeout(2.0)
        try:
            tls = self.ctx.wrap_socket(sock, server_side=True)
        except OSError as exc:  # a plain client, or a client that does not trust us
            self.handshake_errors.append(str(exc))
            return
        self.tls_streams.append(str(tls.version()))
        try:
            super()._handle(tls)
        finally:
            with contextlib.suppress(OSError):
                tls.close()


class Sink:
    """The receiver's side of the link, written from the client's thread."""

    def __init__(self) -> None:
        self.buf = io.BytesIO()
        self.lock = threading.Lock()

    def write(self, data: bytes) -> int:
        with self.lock:
            return self.buf.write(data)

    def value(self) -> bytes:
        with self.lock:
            return self.buf.getvalue()


@pytest.fixture
def trust_test_ca(monkeypatch) -> Path:
    monkeypatch.setenv("SSL_CERT_FILE", str(CA))
    monkeypatch.delenv("SSL_CERT_DIR", raising=False)
    return CA


@pytest.fixture
def system_trust_only(monkeypatch) -> None:
    monkeypatch.delenv("SSL_CERT_FILE", raising=False)
    monkeypatch.delenv("SSL_CERT_DIR", raising=False)


def url(scheme: str, port: int, mount: str = "VRS1", host: str = "127.0.0.1", version: int = 2) -> ntrip.NtripUrl:
    return ntrip.parse_url(f"{scheme}://kart@{host}:{port}/{mount}", version)


def stream_all(caster: Caster, u: ntrip.NtripUrl, n_bytes: int, gga_lines: int = 0, **kw) -> tuple[bytes, dict]:
    """Run a client until the caster's whole capture arrived (and it got ``gga_lines`` GGA); the bytes
    forwarded and the counters."""
    out = Sink()
    c = ntrip.NtripClient(u, PW, out, position=lambda: FIX, **kw)
    with c:
        end = time.monotonic() + 10
        while (c.snapshot()["bytes_received"] < n_bytes or len(caster.gga) < gga_lines) and time.monotonic() < end:
            time.sleep(0.02)
        time.sleep(0.1)
        snap = c.snapshot()
    return out.value(), snap


def fails_to_start(u: ntrip.NtripUrl, password: str = PW) -> tuple[InputError, float]:
    t0 = time.monotonic()
    with pytest.raises(InputError) as e:
        ntrip.NtripClient(u, password, Sink(), send_gga=False).start()
    return e.value, time.monotonic() - t0


def one_clean_line(text: str) -> None:
    assert "\n" not in text.strip() and "Traceback" not in text and "_ssl.c" not in text and PW not in text


# --- the stream over TLS ---

@pytest.mark.parametrize("name", ["pygpsdata-MIXED-RTCM3BADCRC.log", "pygpsdata-NTRIP-USCL00CHL0.log",
                                  "pygpsdata-NTRIP-1300-1302.log"])
@pytest.mark.parametrize("version, chunked", [(2, False), (2, True), (1, False)])
def test_tls_frames_are_exactly_those_over_plain_tcp(shared_data, trust_test_ca, name, version, chunked):
    path = rtcm(shared_data, name)
    data = path.read_bytes()
    want, n = good_frames(path)
    runs = {}
    for scheme, cls in (("ntrip", Caster), ("ntrips", TlsCaster)):
        caster = cls(data, chunked=chunked, chunk=997)
        try:
            runs[scheme] = stream_all(caster, url(scheme, caster.port, "BASE2", version=version), len(data),
                                      send_gga=False)
        finally:
            caster.stop()
        if isinstance(caster, TlsCaster):
            assert caster.tls_streams and all(v.startswith("TLSv1.") for v in caster.tls_streams)
            assert not caster.handshake_errors
    (plain, ps), (tls, ts) = runs["ntrip"], runs["ntrips"]
    assert tls == plain == want and ts["frames"] == ps["frames"] == n
    keys = ("bytes_received", "frames", "by_type", "bad_crc_frames", "framing_errors", "dropped_bytes",
            "bytes_forwarded", "write_errors")
    assert {k: ts[k] for k in keys} == {k: ps[k] for k in keys}
    assert ts["bytes_received"] == len(data)
    assert ts["source"].startswith("ntrips://kart@127.0.0.1:")


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost"])
def test_tls_by_ip_and_by_name_and_gga_goes_back(shared_data, trust_test_ca, host):
    path = rtcm(shared_data, "pygpsdata-RTCM3.log")
    data = path.read_bytes()
    caster = TlsCaster(data)
    try:
        # the VRS wants the rover's GGA: in the request, then every 0.2 s over the TLS stream
        got, snap = stream_all(caster, url("ntrips", caster.port, "VRS1", host=host), len(data), gga_lines=3,
                               gga_interval_s=0.2)
    finally:
        caster.stop()
    assert got == good_frames(path)[0]
    assert len(caster.gga) >= 3 and snap["gga_sent"] >= 3 and "4026.2" in caster.gga[-1]  # 40.4372 N from FIX
    assert PW not in "".join(caster.requests)  # only the Basic-auth form goes on the wire (inside TLS)


def test_tls_stream_dropped_by_the_caster_reconnects(shared_data, trust_test_ca):
    path = rtcm(shared_data, "pygpsdata-RTCM3.log")
    caster = TlsCaster(path.read_bytes(), hold_s=0.2)  # closes each stream after 0.2 s
    c = ntrip.NtripClient(url("ntrips", caster.port, "BASE2"), PW, Sink(), backoff_s=(0.05,))
    try:
        with c:
            end = time.monotonic() + 5
            while c.snapshot()["connected_times"] < 3 and time.monotonic() < end:
                time.sleep(0.05)
            events = [e.message for e in c.events()]
            snap = c.snapshot()
    finally:
        caster.stop()
    assert snap["connected_times"] >= 3 and len(caster.tls_streams) >= 3
    assert any("lost" in m for m in events) and any("back after" in m for m in events)
    assert not any(PW in m for m in events)


def test_tls_wrong_mountpoint_lists_the_table_and_bad_password_is_refused(trust_test_ca):
    caster = TlsCaster(b"")
    try:
        nope, _ = fails_to_start(url("ntrips", caster.port, "NOPE"))
        with pytest.raises(WorkFailed) as refused:
            ntrip.NtripClient(url("ntrips", caster.port), "not-" + PW, Sink(), send_gga=False).start()
    finally:
        caster.stop()
    assert nope.where == "mountpoint" and "VRS1, BASE2" in str(nope)
    assert "401 Unauthorized" in str(refused.value) and "bad user or password" in str(refused.value)
    assert "not-" + PW not in str(refused.value)


# --- certificates the client must not accept ---

def test_untrusted_certificate_is_one_clear_line(system_trust_only):
    caster = TlsCaster(b"")
    try:
        err, took = fails_to_start(url("ntrips", caster.port))
        with pytest.raises(InputError) as table:
            ntrip.fetch_sourcetable("127.0.0.1", caster.port, tls=True)
    finally:
        caster.stop()
    assert err.where == "url" and table.value.where == "caster"
    for e in (err, table.value):
        assert "the caster's TLS certificate is not trusted: unable to get local issuer certificate" in str(e)
        assert "SSL_CERT_FILE" in str(e)
        one_clean_line(str(e))
    assert took < 3 and caster.streams == 0  # nothing was asked of a caster we do not trust
    assert caster.handshake_errors and "unknown ca" in caster.handshake_errors[0]


def test_ssl_cert_file_that_does_not_exist_is_named(monkeypatch, tmp_path):
    missing = tmp_path / "no-such-ca.pem"
    monkeypatch.setenv("SSL_CERT_FILE", str(missing))
    caster = TlsCaster(b"")
    try:
        err, _ = fails_to_start(url("ntrips", caster.port))
    finally:
        caster.stop()
    assert "not trusted" in str(err) and f"SSL_CERT_FILE={missing} is not a file" in str(err)


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost"])
def test_hostname_mismatch_is_one_clear_line(trust_test_ca, host):
    caster = TlsCaster(b"", cert="other-host")  # signed by the trusted CA, for caster.invalid only
    try:
        err, _ = fails_to_start(url("ntrips", caster.port, host=host))
    finally:
        caster.stop()
    assert f"the caster's TLS certificate is not trusted: it is not issued for '{host}'" in str(err)
    one_clean_line(str(err))
    assert caster.streams == 0


def test_expired_certificate_points_at_the_clock(trust_test_ca):
    caster = TlsCaster(b"", cert="expired")  # signed by the trusted CA, valid only during 2020
    try:
        err, _ = fails_to_start(url("ntrips", caster.port))
    finally:
        caster.stop()
    assert "the caster's TLS certificate is not trusted: certificate has expired (check the laptop's clock)" in str(err)
    one_clean_line(str(err))


# --- plain and TLS on the wrong ports: clean and quick ---

def test_plain_client_on_a_tls_port_fails_quickly(trust_test_ca):
    caster = TlsCaster(b"")
    try:
        err, took = fails_to_start(url("ntrip", caster.port))
        with pytest.raises(InputError) as table:
            ntrip.fetch_sourcetable("127.0.0.1", caster.port, tls=False)
    finally:
        caster.stop()
    assert took < 2 and err.where == "url" and "ntrips://" in str(err)
    assert "ntrips://" in str(table.value)
    one_clean_line(str(err))
    one_clean_line(str(table.value))


def test_plain_client_gets_a_tls_alert(trust_test_ca):
    """A TLS server that answers a plain request with a TLS alert record (some do) instead of closing."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)

    def serve() -> None:
        with contextlib.suppress(OSError):
            while True:
                conn, _ = srv.accept()
                with conn:
                    conn.recv(4096)
                    conn.sendall(bytes([0x15, 0x03, 0x03, 0x00, 0x02, 0x02, 0x46]))  # alert: protocol_version

    threading.Thread(target=serve, daemon=True).start()
    try:
        err, took = fails_to_start(url("ntrip", srv.getsockname()[1]))
        with pytest.raises(InputError) as table:
            ntrip.fetch_sourcetable("127.0.0.1", srv.getsockname()[1])
    finally:
        srv.close()
    assert "answered in TLS" in str(err) and "ntrips://" in str(err) and took < 2
    assert "answered in TLS" in str(table.value)


def test_tls_client_on_a_plain_port_fails_cleanly(trust_test_ca):
    caster = Caster(b"")  # answers the (unreadable) request with its table after 3 s
    try:
        err, took = fails_to_start(url("ntrips", caster.port))
    finally:
        caster.stop()
    assert took < 2 * ntrip.CONNECT_TIMEOUT_S + 1  # the source table probe and the stream's request
    assert "TLS" in str(err) and "plain ntrip://" in str(err)
    one_clean_line(str(err))


def test_tls_client_on_a_silent_port_times_out(trust_test_ca):
    srv = socket.socket()  # listens, never accepts: the TCP connect succeeds, no TLS answer ever comes
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    try:
        t0 = time.monotonic()
        with pytest.raises(InputError) as e:
            ntrip.fetch_sourcetable("127.0.0.1", srv.getsockname()[1], tls=True, timeout_s=0.5)
        took = time.monotonic() - t0
    finally:
        srv.close()
    assert 0.4 < took < 2 and "no TLS handshake from the caster within 0.5 s" in str(e.value)
    one_clean_line(str(e.value))


# --- the commands ---

def test_sourcetable_tls_command(cli, trust_test_ca):
    caster = TlsCaster(b"")
    try:
        r = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--tls", "--json")
        plain = cli("ntrip", "sourcetable", f"localhost:{caster.port}", "--tls", "--ntrip-version", "1")
        wrong = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}")
    finally:
        caster.stop()
    assert r.code == ExitStatus.OK, r.err
    j = r.json()
    assert j["caster"] == f"127.0.0.1:{caster.port}" and [m["mountpoint"] for m in j["mountpoints"]] == ["VRS1", "BASE2"]
    assert plain.code == ExitStatus.OK and "VRS1" in plain.out and "BASE2" in plain.out
    assert wrong.code == ExitStatus.USAGE and "ntrips://" in wrong.err and "Traceback" not in wrong.err


def test_sourcetable_untrusted_exits_2_with_one_line(cli, system_trust_only):
    caster = TlsCaster(b"")
    try:
        r = cli("ntrip", "sourcetable", f"127.0.0.1:{caster.port}", "--tls")
    finally:
        caster.stop()
    assert r.code == ExitStatus.USAGE and r.out == ""
    assert len(r.err.strip().splitlines()) == 1 and "the caster's TLS certificate is not trusted" in r.err
    assert "Traceback" not in r.err


def test_record_waypoints_untrusted_exits_2_without_the_password(cli, tmp_path, monkeypatch, system_trust_only):
    import os

    monkeypatch.setenv("AV4EV_NTRIP_PASSWORD", PW)
    master, slave = os.openpty()
    caster = TlsCaster(b"")
    try:
        r = cli("record-waypoints", "--port", os.ttyname(slave), "--ntrip",
                f"ntrips://kart@127.0.0.1:{caster.port}/VRS1", "-o", tmp_path / "t.yaml", "--json")
    finally:
        caster.stop()
        os.close(master)
        os.close(slave)
    assert r.code == ExitStatus.USAGE and "--ntrip" in r.err and "the caster's TLS certificate is not trusted" in r.err
    assert len(r.err.strip().splitlines()) == 1 and "Traceback" not in r.err
    assert PW not in r.err + r.out and not (tmp_path / "t.yaml").exists()


def test_a_web_server_saying_plain_http_to_an_https_port_gets_the_tls_hint():
    """nginx and others answer a plain request on their TLS port with a 400 that says so."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def answer() -> None:
        for _ in range(3):  # the source-table probe for GGA, then the stream request
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(2.0)
                with contextlib.suppress(OSError):
                    conn.recv(4096)
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/html\r\n\r\n"
                                 b"<html>The plain HTTP request was sent to HTTPS port</html>")

    t = threading.Thread(target=answer, daemon=True)
    t.start()
    try:
        with pytest.raises(WorkFailed) as e:
            ntrip.NtripClient(url("ntrip", port), PW, io.BytesIO(), send_gga=False).start()
    finally:
        srv.close()
    assert "400 Bad Request" in str(e.value) and "is it a TLS (ntrips://) caster?" in str(e.value)
    assert PW not in str(e.value)
