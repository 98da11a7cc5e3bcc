"""The ``--ntrip`` options shared by ``record-waypoints``, ``preflight`` and ``drive --backend kart``.

The options are defined once here and checked once (:func:`corrections_config`), before any
device is opened; the password is read then (``AV4EV_NTRIP_PASSWORD`` or a hidden prompt).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import typer

from av4ev_cli.cli.options import as_flags, positive
from av4ev_cli.errors import InputError

if TYPE_CHECKING:
    from av4ev_cli.gnss.corrections import CorrectionsConfig

NTRIP = typer.Option(None, "--ntrip", metavar="URL",
                     help="RTK corrections from a caster: ntrip://USER@HOST:PORT/MOUNTPOINT (ntrips:// for TLS); "
                          "password from AV4EV_NTRIP_PASSWORD or a prompt.")
NTRIP_VERSION = typer.Option(2, "--ntrip-version", min=1, max=2, help="NTRIP protocol version, 1 or 2.")
GGA_INTERVAL = typer.Option(10.0, "--gga-interval", metavar="S", help="Seconds between GGA sent to a VRS caster.")


def rtcm_port_option(receiver_flag: str) -> str:
    """``--rtcm-port`` (its help names the command's receiver option)."""
    return typer.Option(None, "--rtcm-port", metavar="DEVICE",
                        help=f"Serial device the corrections go to (default the {receiver_flag} receiver; needed "
                             "with --gpsd).")


def corrections_config(url: str | None, version: int, rtcm_port: str | None, gga_interval_s: float, *,
                       receiver_port: str | None, gpsd: str | None, baud: int, receiver_flag: str,
                       command: str) -> CorrectionsConfig | None:
    """The checked ``--ntrip`` options (None without ``--ntrip``); InputError naming the flag otherwise.

    ``receiver_port``/``gpsd``: the command's live GNSS source (``receiver_flag`` names its port
    option in messages); with gpsd the corrections need ``--rtcm-port``.
    """
    if url is None:
        if rtcm_port is not None:
            raise InputError("--rtcm-port goes with --ntrip", command)
        return None
    from av4ev_cli.cli.ntrip_cmd import NTRIP_FLAGS, read_password
    from av4ev_cli.gnss import ntrip
    from av4ev_cli.gnss.corrections import CorrectionsConfig

    if receiver_port is None and gpsd is None:
        raise InputError(f"--ntrip needs a live receiver: {receiver_flag} or --gpsd", command)
    if gpsd is not None and rtcm_port is None:
        raise InputError("with --gpsd, gpsd owns the receiver's port: give --rtcm-port DEVICE for the corrections",
                         "--ntrip")
    positive(gga_interval_s, "--gga-interval")
    with as_flags(NTRIP_FLAGS):
        parsed = ntrip.parse_url(url, version)
    same = rtcm_port is not None and rtcm_port == receiver_port
    return CorrectionsConfig(parsed, read_password(), None if same else rtcm_port, baud, gga_interval_s)


def start(corrections: object) -> None:
    """Connect, with the core's parameter names mapped to the flags."""
    from av4ev_cli.cli.ntrip_cmd import NTRIP_FLAGS

    with as_flags({**NTRIP_FLAGS, "rtcm_port": "--rtcm-port"}):
        corrections.start()  # type: ignore[attr-defined]
