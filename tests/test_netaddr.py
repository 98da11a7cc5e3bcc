"""av4ev_cli.netaddr: the one HOST[:PORT] parser, and the four places that use it."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from av4ev_cli.cli.drive_cmd import parse_host_port as foxglove_address
from av4ev_cli.errors import ExitStatus, InputError
from av4ev_cli.gnss import ntrip
from av4ev_cli.gnss.sources.gpsd import parse_host_port as gpsd_address
from av4ev_cli.netaddr import format_host_port, parse_host_port


@pytest.mark.parametrize("text, want", [
    ("caster.example.org", ("caster.example.org", 2101)),
    ("caster.example.org:2102", ("caster.example.org", 2102)),
    ("  10.0.0.2:65535 ", ("10.0.0.2", 65535)),
    ("[::1]", ("::1", 2101)),
    ("[::1]:2102", ("::1", 2102)),
    ("[fe80::1%eth0]:2102", ("fe80::1%eth0", 2102)),
    ("::1", ("::1", 2101)),  # a bare IPv6 address is a host: it needs brackets to carry a port
    ("2001:db8::7", ("2001:db8::7", 2101)),
])
def test_host_with_optional_port(text, want):
    assert parse_host_port(text, 2101, "caster") == want


@pytest.mark.parametrize("text, says", [
    ("", "no address"),
    ("   ", "no address"),
    (":2101", "no host"),
    ("host:", "no port after ':'"),
    ("host:0", "the port 0 is out of range"),
    ("host:65536", "the port 65536 is out of range"),
    ("host:abc", "the port 'abc' is not a number"),
    ("host:-1", "the port '-1' is not a number"),
    ("host:２１０１", "the port '２１０１' is not a number"),  # full-width digits are not a port
    ("[::1", "no closing ']'"),
    ("[::1]2101", "unexpected '2101' after ']'"),
    ("[]:2101", "no host"),
    ("my host:2101", "is not a host name or address"),
    ("user@host:2101", "is not a host name or address"),
    ("host/MP", "is not a host name or address"),
])
def test_bad_addresses_are_one_line_naming_where(text, says):
    with pytest.raises(InputError) as e:
        parse_host_port(text, 2101, "caster")
    msg = str(e.value)
    assert e.value.where == "caster" and msg.startswith("caster: ") and says in msg
    assert "\n" not in msg and "HOST[:PORT]" in msg and "e.g. example.org:2101 or [::1]:2101" in msg


def test_required_port():
    assert parse_host_port("h:1", None, "x") == ("h", 1)
    assert parse_host_port("::1:8765", None, "x") == ("::1", 8765)  # the last field is the required port
    for text in ("h", "[::1]"):
        with pytest.raises(InputError, match="x: no port .*expected HOST:PORT"):
            parse_host_port(text, None, "x")


@pytest.mark.parametrize("text, want", [
    ("8765", ("127.0.0.1", 8765)), ("0", ("127.0.0.1", 0)), ("0.0.0.0:8765", ("0.0.0.0", 8765)),
    ("localhost:0", ("localhost", 0)), ("[::]:8765", ("::", 8765)), ("::1:8765", ("::1", 8765)),
])
def test_foxglove_optional_host_and_port_zero(text, want):
    assert foxglove_address(text, "--foxglove") == want


@pytest.mark.parametrize("text", ["", "host:port", "70000", "host:", ":8765", "[::1]", "a b:1"])
def test_foxglove_bad(text):
    with pytest.raises(InputError) as e:
        foxglove_address(text, "--foxglove")
    assert e.value.where == "--foxglove" and "[HOST:]PORT" in str(e.value) and "0-65535" in str(e.value)


def test_gpsd_defaults():
    assert gpsd_address("localhost") == ("localhost", 2947)
    assert gpsd_address("[::1]") == ("::1", 2947)
    with pytest.raises(InputError) as e:
        gpsd_address("h:0", "--gpsd")
    assert e.value.where == "--gpsd" and "example.org:2947" in str(e.value)


@pytest.mark.parametrize("text, want", [
    ("ntrip://me@[::1]:2102/MP", ("::1", 2102)),
    ("ntrip://me@[2001:db8::7]/MP", ("2001:db8::7", 2101)),
    ("ntrips://caster.example.org:443/MP", ("caster.example.org", 443)),
])
def test_ntrip_url_authority(text, want):
    u = ntrip.parse_url(text)
    assert (u.host, u.port) == want and u.mountpoint == "MP"


@pytest.mark.parametrize("text, says", [("ntrip://me@h:0/MP", "the port 0 is out of range"),
                                         ("ntrip://me@[::1/MP", "no closing ']'"),
                                         ("ntrip://me@h:x/MP", "the port 'x' is not a number")])
def test_ntrip_url_bad_authority(text, says):
    with pytest.raises(InputError) as e:
        ntrip.parse_url(text)
    assert e.value.where == "url" and says in str(e.value)


def test_sourcetable_command_address(cli):
    r = cli("ntrip", "sourcetable", "[::1")
    assert r.code == ExitStatus.USAGE and "HOST[:PORT]" in r.err and "no closing ']'" in r.err and "Traceback" not in r.err


_label = st.text("abcdefghijklmnopqrstuvwxyz0123456789-", min_size=1, max_size=12)
_hosts = st.one_of(
    st.lists(_label, min_size=1, max_size=4).map(".".join),
    st.ip_addresses().map(str),
)


@given(_hosts, st.integers(1, 65535))
def test_format_then_parse_round_trips(host, port):
    text = format_host_port(host, port)
    assert parse_host_port(text, 2101, "caster") == (host, port)
    assert parse_host_port(text, None, "caster") == (host, port)
    u = ntrip.parse_url(f"ntrip://u@{text}/MP")
    assert (u.host, u.port) == (host, port)


@pytest.mark.parametrize("text", ["a..b:2101", "x" * 64 + ".example.org", ".leading", "x" * 300])
def test_a_host_name_no_resolver_would_take_is_one_line(text):
    with pytest.raises(InputError, match="is not a valid host name") as e:
        parse_host_port(text, 2101, "--gpsd")
    assert e.value.where == "--gpsd"
