"""``av4ev emulate``: a software kart (MCS serial on a pty, SLCAN adapter on a pty) for rehearsals and tests."""

from __future__ import annotations

import time
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, positive
from av4ev_cli.errors import ExitStatus, InputError

if TYPE_CHECKING:
    from av4ev_cli.emulate.emulator import Emulator
    from av4ev_cli.emulate.launch import PtyLinks
    from av4ev_cli.links.dbc import BusSpec


class GnssHeading(StrEnum):
    """``--gnss-heading``: the dual-antenna heading sentence the emulated receiver sends."""

    hdt = "hdt"
    hrp = "hrp"
    none = "none"


class GnssFixMode(StrEnum):
    """``--gnss-fix``: the emulated receiver's solution (rtcm: from the corrections it is sent)."""

    fixed = "fixed"
    float = "float"
    none = "none"
    rtcm = "rtcm"


def emulate(
    mcs_link: Path = typer.Option(None, "--mcs-link", metavar="PATH", help="Also make a symlink PATH to the MCS serial pty."),
    slcan_link: Path = typer.Option(None, "--slcan-link", metavar="PATH", help="Also make a symlink PATH to the SLCAN adapter pty."),
    gnss_link: Path = typer.Option(None, "--gnss-link", metavar="PATH",
                                   help="Also emulate the GNSS receiver (NMEA GGA/RMC/GST at 10 Hz with the dual-antenna "
                                        "heading; takes RTCM 3 corrections on the same pty) on a pty, and make a "
                                        "symlink PATH to it."),
    imu_link: Path = typer.Option(None, "--imu-link", metavar="PATH",
                                  help="Also emulate the BNO055 IMU (UART register protocol) on a pty, and make a "
                                       "symlink PATH to it."),
    track: str = typer.Option("purdue-gp", "--track", help="Track whose origin the GNSS reports in; the kart starts "
                              "on its start line (with --gnss-link/--imu-link)."),
    gnss_heading: GnssHeading = typer.Option(GnssHeading.hdt, "--gnss-heading", case_sensitive=False, help="Dual-antenna heading sentence: hdt, hrp "
                                     "(Septentrio $PSSN,HRP) or none."),
    gnss_fix: GnssFixMode = typer.Option(GnssFixMode.fixed, "--gnss-fix", case_sensitive=False, help="The emulated receiver's solution: fixed (RTK fixed), "
                                 "float (RTK float), none (no fix), or rtcm (follows the RTCM corrections written to "
                                 "its pty: RTK fixed while the last is at most 5 s old, float up to 30 s, else GPS)."),
    imu_offset: float = typer.Option(137.0, "--imu-offset", metavar="DEG",
                                     help="The BNO055's arbitrary heading zero (IMU mode), degrees."),
    vehicle: str = typer.Option("av4ev-gokart", "--vehicle", help="Vehicle file whose actuators block drives the plant."),
    silence: list[str] = typer.Option(None, "--silence", metavar="ID", help="Kill the subsystem sending this frame ID (0x101 or a name); repeatable."),
    error_frames: float = typer.Option(0.0, "--error-frames", metavar="RATE", help="Inject error frames per second on the in-process bus (SLCAN does not carry them)."),
    corrupt_serial: float = typer.Option(0.0, "--corrupt-serial", metavar="P", help="Corrupt this fraction (0..1) of the serial bytes the MCS sends."),
    duration: float = typer.Option(None, "--duration", metavar="S", help="Stop after S seconds (default: run until Ctrl-C or SIGTERM)."),
    channel: str = typer.Option(None, "--channel", help="Name of the in-process python-can virtual bus (default: a unique name)."),
    seed: int = typer.Option(None, "--seed", help="Seed of the fault injector (corrupt bytes)."),
    json_out: bool = JSON,
) -> int:
    """Run a software kart: the MCS on a serial pty and the CAN bus on an SLCAN pty.

    With --gnss-link / --imu-link also a GNSS receiver and a BNO055 IMU on their own ptys,
    reporting the kart's pose on --track.

    Like the firmware, the MCS keeps acting on the last command when the laptop goes silent
    (there is no serial timeout). On the real kart the remote kill switch is the safety net.

    Examples:
      av4ev emulate --mcs-link /tmp/mcs --slcan-link /tmp/slcan
      av4ev can-monitor --interface slcan --channel /tmp/slcan --check
      av4ev emulate --mcs-link /tmp/mcs --gnss-link /tmp/gnss --imu-link /tmp/imu
    """
    from av4ev_cli.emulate.emulator import Emulator
    from av4ev_cli.emulate.launch import Faults, PoseOptions, PtyLinks, emulator_config, ports_summary, stopped_line
    from av4ev_cli.links.dbc import load_dbc

    env = get_env()
    if error_frames < 0 or error_frames != error_frames or error_frames > 10000:
        raise InputError(f"must be from 0 to 10000 per second, got {error_frames}", "--error-frames")
    if not 0.0 <= corrupt_serial <= 1.0:
        raise InputError(f"must be a fraction from 0 to 1, got {corrupt_serial}", "--corrupt-serial")
    if duration is not None:
        positive(duration, "--duration")
    dbc = load_dbc()
    faults = Faults(_silenced(silence or [], dbc), error_frames, corrupt_serial, seed)
    if not -360.0 <= imu_offset <= 360.0:
        raise InputError(f"must be from -360 to 360 degrees, got {imu_offset}", "--imu-offset")
    links = PtyLinks({opt: p for opt, p in (("--mcs-link", mcs_link), ("--slcan-link", slcan_link),
                                            ("--gnss-link", gnss_link), ("--imu-link", imu_link)) if p is not None})
    links.check()
    pose = PoseOptions(gnss_link is not None, imu_link is not None, track, gnss_heading, gnss_fix, imu_offset)
    emu = Emulator(emulator_config(vehicle, pose, faults, channel or "", env.search("calibrations"),
                                   env.search("tracks")), dbc)
    started: float | None = None
    try:
        emu.start()
        links.make(emu)
        if json_out:
            env.print_json(ports_summary(emu, links))
        else:
            _print_ports(emu, links, gnss_heading, gnss_fix, faults.silence)
        started = time.monotonic()
        emu.run(duration_s=duration)
    finally:
        emu.close()
        links.remove()
        if not json_out and started is not None:  # also after Ctrl-C / SIGTERM: what the kart heard
            env.info(stopped_line(emu.stats, time.monotonic() - started, bool(emu.gnss_port)))
    return ExitStatus.OK


def _silenced(silence: list[str], dbc: BusSpec) -> frozenset[int]:
    """The frame IDs of --silence (0x101 or a message name of the DBC)."""
    from av4ev_cli.links.can_bus import parse_frame_id

    names = {s.name: fid for fid, s in dbc.by_id.items()}
    return frozenset(parse_frame_id(s, "--silence", names) for s in silence)


def _print_ports(emu: Emulator, links: PtyLinks, gnss_heading: str, gnss_fix: str, silenced: frozenset[int]) -> None:
    """The ptys (and their links) on the terminal, the silenced IDs, and how to stop."""
    env = get_env()

    def arrow(opt: str) -> str:
        p = links.wanted.get(opt)
        return f"  -> {p}" if p else ""

    env.info(f"MCS serial port (115200 8N1): {emu.mcs_port}" + arrow("--mcs-link"))
    env.info(f"SLCAN adapter (50 kbit/s bus): {emu.slcan_port}" + arrow("--slcan-link"))
    if emu.gnss_port:
        env.info(f"GNSS receiver (NMEA, 10 Hz, heading {gnss_heading}, fix {gnss_fix}; RTCM in): {emu.gnss_port}"
                 + arrow("--gnss-link"))
    if emu.imu_port:
        env.info(f"BNO055 IMU (UART 115200 8N1): {emu.imu_port}" + arrow("--imu-link"))
    if silenced:
        env.info("silenced: " + ", ".join(f"0x{f:03X}" for f in sorted(silenced)))
    env.info("running; Ctrl-C stops")
