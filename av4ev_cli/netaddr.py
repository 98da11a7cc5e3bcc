"""Network addresses as the user types them: ``HOST[:PORT]`` (gpsd, NTRIP casters) and ``[HOST:]PORT``
(servers the tool opens, such as the Foxglove WebSocket).

IPv6 literals go in brackets to carry a port (``[::1]:2101``); a bare IPv6 literal (``::1``) is taken
as a host when the port may be left out. Errors are one-line :class:`InputError` s naming ``where``.
"""

from __future__ import annotations

from av4ev_cli.errors import InputError

MAX_PORT = 65535
_BAD_HOST_CHARS = frozenset(" \t\r\n/@[]")


def _form(default_port: int | None, default_host: str | None) -> str:
    if default_host is not None:
        return "[HOST:]PORT" if default_port is None else "[HOST][:PORT]"
    return "HOST:PORT" if default_port is None else "HOST[:PORT]"


def _example(default_port: int | None, default_host: str | None) -> str:
    port = default_port if default_port else 8765
    if default_host is not None and default_port is None:
        return f"{port} or 0.0.0.0:{port}"
    return f"example.org:{port} or [::1]:{port}"


def parse_host_port(text: str, default_port: int | None, where: str, *, default_host: str | None = None,
                    min_port: int = 1) -> tuple[str, int]:
    """``HOST[:PORT]`` -> (host, port), the brackets of an IPv6 host removed.

    ``default_port`` None: the port must be given. ``default_host`` given: the host may be left out,
    so that ``8765`` alone is a port (``[HOST:]PORT``). ``min_port`` 0 lets "port 0" (any free port)
    through, for servers. InputError(``where``) on anything else: empty text or host, a port that is
    not a number or not in ``min_port``..65535, an unclosed ``[``, a host with spaces, ``/`` or ``@``.
    """
    raw = text if isinstance(text, str) else ""
    s = raw.strip()
    lo = min_port
    form, example = _form(default_port, default_host), _example(default_port, default_host)

    def bad(why: str) -> InputError:
        return InputError(f"{why} in {raw!r}: expected {form} with a port {lo}-{MAX_PORT}, e.g. {example}", where)

    if not s:
        raise InputError(f"no address: expected {form} with a port {lo}-{MAX_PORT}, e.g. {example}", where)
    port_text: str | None
    if s.startswith("["):
        end = s.find("]")
        if end < 0:
            raise bad("no closing ']' after the IPv6 address")
        host, rest = s[1:end], s[end + 1:]
        if rest and not rest.startswith(":"):
            raise bad(f"unexpected {rest!r} after ']'")
        port_text = rest[1:] if rest else None
    elif default_host is not None and s.isdigit():
        host, port_text = default_host, s
    elif s.count(":") == 1 or (s.count(":") > 1 and default_port is None):
        host, _, port_text = s.rpartition(":")  # a required port is the last field, even after a bare IPv6
    else:
        host, port_text = s, None  # a name, an IPv4 address or a bare IPv6 address
    if not host:
        raise bad("no host")
    if any(c in _BAD_HOST_CHARS for c in host):
        raise bad(f"{host!r} is not a host name or address")
    if ":" not in host:  # a name: each label 1-63 characters, the whole at most 253 (RFC 1035), as idna checks
        try:
            host.encode("idna")
        except UnicodeError:
            raise bad(f"{host[:40]!r} is not a valid host name (empty or over-long label)") from None
    if port_text is None:
        if default_port is None:
            raise bad("no port")
        return host, default_port
    if not port_text.isdigit() or not port_text.isascii():
        raise bad(f"the port {port_text!r} is not a number" if port_text else "no port after ':'")
    port = int(port_text)
    if not lo <= port <= MAX_PORT:
        raise bad(f"the port {port} is out of range")
    return host, port


def format_host_port(host: str, port: int) -> str:
    """``HOST:PORT`` as the user would type it back (an IPv6 host in brackets)."""
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
