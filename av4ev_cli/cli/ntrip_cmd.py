"""``av4ev ntrip``: NTRIP caster tools, and the ``--ntrip`` password rule the live commands share."""

from __future__ import annotations

import os
from typing import Any

import typer

from av4ev_cli.cli.env import Environment, get_env
from av4ev_cli.cli.options import JSON, as_flags, parse_origin_opt
from av4ev_cli.errors import ExitStatus, InputError

PASSWORD_ENV = "AV4EV_NTRIP_PASSWORD"
NTRIP_FLAGS = {"url": "--ntrip", "version": "--ntrip-version", "gga_interval_s": "--gga-interval",
               "mountpoint": "--ntrip", "caster": "--ntrip"}

app = typer.Typer(help="NTRIP caster tools.", no_args_is_help=True)


def read_password() -> str:
    """The caster password: ``AV4EV_NTRIP_PASSWORD`` (may be empty for an open caster), else a hidden
    prompt on a terminal; never from the command line."""
    pw = os.environ.get(PASSWORD_ENV)
    if pw is not None:
        return pw
    env = get_env()
    if not env.stdin_is_terminal:
        raise InputError(f"no caster password: set {PASSWORD_ENV} (empty for an open caster), or run on a "
                         "terminal to be asked", "--ntrip")
    return env.ask("NTRIP password: ", secret=True)


@app.callback()
def _group() -> None:
    """NTRIP caster tools."""


@app.command("sourcetable")
def sourcetable(
    caster: str = typer.Argument(..., metavar="HOST[:PORT]", help="Caster address (port default 2101)."),
    origin: str = typer.Option(None, "--origin", metavar="LAT,LON", help="Sort by distance from here (the kart or the track's origin)."),
    tls: bool = typer.Option(False, "--tls", help="Connect with TLS (an ntrips:// caster)."),
    version: int = typer.Option(2, "--ntrip-version", min=1, max=2, help="NTRIP protocol version, 1 or 2."),
    user: str = typer.Option("", "--user", help=f"User, for casters that guard their table (password from {PASSWORD_ENV})."),
    json_out: bool = JSON,
) -> int:
    """List a caster's mountpoints (format, systems, VRS or not), nearest first with --origin.

    Examples:
      av4ev ntrip sourcetable rtk2go.com:2101 --origin 40.437,-86.944
      av4ev ntrip sourcetable caster.example.org --json
    """
    from av4ev_cli.gnss import ntrip
    from av4ev_cli.netaddr import format_host_port, parse_host_port

    env = get_env()
    with as_flags({"caster": "HOST[:PORT]"}):
        host, port = parse_host_port(caster, ntrip.DEFAULT_PORT, "caster")
        where = parse_origin_opt(origin)
        password = os.environ.get(PASSWORD_ENV) if user else None
        table = ntrip.fetch_sourcetable(host, port, tls, version, user, password)
    rows: list[dict[str, Any]] = []
    for m in table:
        dist = m.distance_km(where.lat_deg, where.lon_deg) if where is not None else None
        rows.append({"mountpoint": m.name, "identifier": m.identifier, "format": m.format, "details": m.details,
                     "systems": m.nav_system, "country": m.country, "lat": m.lat_deg, "lon": m.lon_deg,
                     "vrs": m.nmea, "distance_km": None if dist is None else round(dist, 2)})
    if where is not None:
        rows.sort(key=lambda r: (r["distance_km"] is None, r["distance_km"] or 0.0))
    if json_out:
        env.print_json({"caster": format_host_port(host, port), "mountpoints": rows})
        return ExitStatus.OK
    _print_table(env, f"{format_host_port(host, port)}: {len(rows)} mountpoint(s)", rows)
    return ExitStatus.OK


def _print_table(env: Environment, title: str, rows: list[dict[str, Any]]) -> None:
    """The mountpoints as a table on stdout; the caster's text printed literally (:mod:`av4ev_cli.cli.literal`)."""
    from rich.console import Console
    from rich.table import Table

    from av4ev_cli.cli.literal import cell

    t = Table(title=cell(title))
    for col in ("mountpoint", "format", "systems", "VRS", "km", "identifier"):
        t.add_column(col, justify="right" if col == "km" else "left")
    for r in rows:
        t.add_row(cell(r["mountpoint"]), cell(r["format"]), cell(r["systems"]), "yes" if r["vrs"] else "no",
                  "-" if r["distance_km"] is None else f"{r['distance_km']:.1f}", cell(r["identifier"]))
    Console(file=env.out, highlight=False, soft_wrap=True).print(t)
