"""A caster that echoes the credentials (its status line, its error page, its source table): no path of the
NTRIP client lets the password or the Basic token through (issue 22, item 11)."""

from __future__ import annotations

import base64
import io
import time

import pytest
from _caster import TABLE, Caster

from av4ev_cli.errors import InputError, WorkFailed
from av4ev_cli.gnss import ntrip
from av4ev_cli.gnss.corrections import Corrections, CorrectionsConfig

# a quote and a backslash: repr() of a status line that held it raw would escape it past a plain search
PW = "s3cr'et\\Pw"
TOKEN = base64.b64encode(f"kart:{PW}".encode()).decode()
ECHO = f"user kart, password {PW}, Authorization: {{auth}}, token {TOKEN}"


def leaks(text: str) -> list[str]:
    """The forms of the credentials found in ``text``, including what repr() makes of the password."""
    return [s for s in (PW, repr(PW)[1:-1], TOKEN, "s3cr") if s in text]


def echoing(status: str, body: str = "", content_type: str = "text/plain", **kw) -> Caster:
    head = f"HTTP/1.1 {status} {ECHO}\r\nContent-Type: {content_type}\r\nX-Echo: {ECHO}\r\n\r\n"
    return Caster(b"", password=PW, answer=(head + body.replace("{echo}", ECHO)).encode(), **kw)


def url(caster: Caster, mount: str = "VRS1") -> ntrip.NtripUrl:
    return ntrip.parse_url(f"ntrip://kart@127.0.0.1:{caster.port}/{mount}")


def start_error(caster: Caster, mount: str = "VRS1") -> Exception:
    client = ntrip.NtripClient(url(caster, mount), PW, io.BytesIO(), send_gga=False)
    try:
        with pytest.raises((InputError, WorkFailed)) as err:
            client.start()
    finally:
        client.stop()
        caster.stop()
    return err.value


@pytest.mark.parametrize("status", ["500 Internal Server Error", "503 Service Unavailable", "302 Found", "418 Teapot"])
def test_sourcetable_refused_with_any_status(status):
    caster = echoing(status, "error page: {echo}\r\n")
    try:
        with pytest.raises(InputError) as err:
            ntrip.fetch_sourcetable("127.0.0.1", caster.port, user="kart", password=PW)
    finally:
        caster.stop()
    assert "sent no source table" in str(err.value) and "***" in str(err.value)
    assert leaks(str(err.value)) == []


def test_sourcetable_401_and_403_with_the_header_echoed():
    for status in ("401 Unauthorized", "403 Forbidden"):
        caster = echoing(status)
        try:
            with pytest.raises(WorkFailed) as err:
                ntrip.fetch_sourcetable("127.0.0.1", caster.port, user="kart", password=PW)
        finally:
            caster.stop()
        assert status.split()[0] in str(err.value) and leaks(str(err.value)) == []


def test_sourcetable_entries_that_hold_the_credentials():
    table = TABLE.replace("Purdue VRS", f"echo {PW} Basic {TOKEN}") + f"STR;{PW};x;RTCM 3;;2;GPS;;USA;1;2;0;\r\n"
    caster = Caster(b"", password=PW, table=table)
    try:
        got = ntrip.fetch_sourcetable("127.0.0.1", caster.port, user="kart", password=PW)
    finally:
        caster.stop()
    assert [m.name for m in got] == ["VRS1", "BASE2", "***"]
    assert got[0].identifier == "echo *** Basic ***"
    assert leaks(repr(got)) == []


@pytest.mark.parametrize("status", ["500 Internal Server Error", "400 Bad Request", "502 Bad Gateway"])
def test_stream_refused_with_any_status(status):
    err = start_error(echoing(status, "{echo}"))
    assert isinstance(err, WorkFailed) and f"answered 'HTTP/1.1 {status.split()[0]}" in str(err)
    assert leaks(str(err)) == []


def test_stream_refused_401_with_an_error_page_that_echoes():
    err = start_error(echoing("401 Unauthorized", "you sent {echo}"))
    assert isinstance(err, WorkFailed) and "refused user 'kart'" in str(err) and "you sent" in str(err)
    assert leaks(str(err)) == []


def test_a_web_page_instead_of_a_stream():
    err = start_error(echoing("200 OK", "<html>{echo}</html>", content_type="text/html"))
    assert isinstance(err, InputError) and "without an NTRIP stream" in str(err) and leaks(str(err)) == []


def test_mountpoint_names_in_the_table_of_a_refusal():
    names = TABLE + f"STR;{PW};x;RTCM 3;;2;GPS;;USA;1;2;0;\r\nSTR;Basic {TOKEN};x;RTCM 3;;2;GPS;;USA;1;2;0;\r\n"
    for mount, version in (("NOPE", 1), ("NOPE", 2)):  # v1: the table in place of the stream; v2: 404, then GET /
        caster = Caster(b"", password=PW, table=names)
        client = ntrip.NtripClient(ntrip.parse_url(f"ntrip://kart@127.0.0.1:{caster.port}/{mount}", version), PW,
                                   io.BytesIO(), send_gga=False)
        try:
            with pytest.raises(InputError) as err:
                client.start()
        finally:
            caster.stop()
        assert "VRS1, BASE2" in str(err.value) and leaks(str(err.value)) == [], str(err.value)


def test_reconnect_events_and_the_corrections_report(shared_data):
    """The stream is served once, dropped, then every reconnect is answered with the credentials echoed: the
    events, the live rows and the report of the corrections hold none of them."""
    data = (shared_data / "rtcm" / "pygpsdata-RTCM3.log").read_bytes()
    answer = f"HTTP/1.1 503 busy {ECHO}\r\nContent-Type: text/plain\r\n\r\n{ECHO}".encode()
    caster = Caster(data, password=PW, hold_s=0.2, answer=answer, answer_after=1)
    corr = Corrections(CorrectionsConfig(url(caster), PW))
    corr.client.backoff_s = (0.05,)
    corr.attach_receiver_port(io.BytesIO())
    try:
        with corr:
            end = time.monotonic() + 5
            events: list = []
            while time.monotonic() < end and not any(e.kind == "note" for e in events):
                events += corr.events()
                time.sleep(0.05)
            report, rows = corr.report(), corr.rows()
    finally:
        caster.stop()
    notes = [e.message for e in events if e.kind == "note"]
    assert any(e.kind == "disconnected" for e in events) and notes, events
    assert "answered 'HTTP/1.1 503 busy user kart, password ***" in notes[0]
    assert report["frames"] == 11 and report["bad_crc_frames"] == 0
    assert leaks(repr(events) + repr(report) + repr(rows)) == []
