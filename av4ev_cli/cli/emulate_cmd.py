"""``av4ev emulate``: a software kart (MCS serial on a pty, SLCAN adapter on a pty) for rehearsals and tests."""

from __future__ import annotations

import os
import time
from enum import StrEnum
from pathlib import Path

import typer

from av4ev_cli.cli.env import get_env
from av4ev_cli.cli.options import JSON, positive
from av4ev_cli.errors import ExitStatus, InputError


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
    from av4ev_cli.emulate.emulator import Emulator, EmulatorConfig
    from av4ev_cli.files import check_output
    from av4ev_cli.links.can_bus import parse_frame_id
    from av4ev_cli.links.dbc import load_dbc
    from av4ev_cli.plant import PlantParams
    from av4ev_cli.resources import open_vehicle

    env = get_env()
    if error_frames < 0 or error_frames != error_frames or error_frames > 10000:
        raise InputError(f"must be from 0 to 10000 per second, got {error_frames}", "--error-frames")
    if not 0.0 <= corrupt_serial <= 1.0:
        raise InputError(f"must be a fraction from 0 to 1, got {corrupt_serial}", "--corrupt-serial")
    if duration is not None:
        positive(duration, "--duration")
    dbc = load_dbc()
    names = {s.name: fid for fid, s in dbc.by_id.items()}
    silenced = frozenset(parse_frame_id(s, "--silence", names) for s in (silence or []))

    if not -360.0 <= imu_offset <= 360.0:
        raise InputError(f"must be from -360 to 360 degrees, got {imu_offset}", "--imu-offset")
    links = [(p, opt) for p, opt in ((mcs_link, "--mcs-link"), (slcan_link, "--slcan-link"),
                                     (gnss_link, "--gnss-link"), (imu_link, "--imu-link")) if p is not None]
    for p, opt in links:
        if p.is_symlink() or p.exists():
            raise InputError("exists; refusing to replace it (choose another path or delete it)", f"{opt} {p}")
        check_output(p, where=f"{opt} {p}")
    veh = open_vehicle(vehicle, env.search("calibrations"))
    params = PlantParams.from_vehicle(veh)
    pose_kw: dict = {}
    if gnss_link is not None or imu_link is not None:
        from av4ev_cli.emulate.emulator import pose_sensors
        from av4ev_cli.resources import open_track

        t = open_track(track, env.search("tracks"))
        pose_kw = pose_sensors(t, veh, gnss=gnss_link is not None, imu=imu_link is not None,
                               gnss_heading=gnss_heading, imu_heading_offset_deg=imu_offset)
    emu = Emulator(EmulatorConfig(params=params, channel=channel or "", silence=silenced, error_frames_hz=error_frames,
                                  corrupt_serial=corrupt_serial, seed=seed, gnss_fix=gnss_fix, **pose_kw), dbc)
    made: list[tuple[Path, str]] = []
    started: float | None = None
    try:
        emu.start()
        for p, opt in links:
            port = {"--mcs-link": emu.mcs_port, "--slcan-link": emu.slcan_port, "--gnss-link": emu.gnss_port,
                    "--imu-link": emu.imu_port}[opt]
            assert port is not None
            try:
                os.symlink(port, p)
            except OSError as exc:
                raise InputError(f"cannot make the link: {exc.strerror or exc}", f"{opt} {p}") from None
            made.append((p, port))
        if json_out:
            env.print_json({"mcs_port": emu.mcs_port, "slcan_port": emu.slcan_port, "virtual_channel": emu.channel,
                            "mcs_link": str(mcs_link) if mcs_link else None,
                            "slcan_link": str(slcan_link) if slcan_link else None,
                            "gnss_port": emu.gnss_port, "imu_port": emu.imu_port,
                            "gnss_link": str(gnss_link) if gnss_link else None,
                            "imu_link": str(imu_link) if imu_link else None})
        else:
            env.info(f"MCS serial port (115200 8N1): {emu.mcs_port}" + (f"  -> {mcs_link}" if mcs_link else ""))
            env.info(f"SLCAN adapter (50 kbit/s bus): {emu.slcan_port}" + (f"  -> {slcan_link}" if slcan_link else ""))
            if emu.gnss_port:
                env.info(f"GNSS receiver (NMEA, 10 Hz, heading {gnss_heading}, fix {gnss_fix}; RTCM in): {emu.gnss_port}"
                         + (f"  -> {gnss_link}" if gnss_link else ""))
            if emu.imu_port:
                env.info(f"BNO055 IMU (UART 115200 8N1): {emu.imu_port}" + (f"  -> {imu_link}" if imu_link else ""))
            if silenced:
                env.info("silenced: " + ", ".join(f"0x{f:03X}" for f in sorted(silenced)))
            env.info("running; Ctrl-C stops")
        started = time.monotonic()
        emu.run(duration_s=duration)
    finally:
        emu.close()
        for p, port in made:
            try:
                if p.is_symlink() and os.readlink(p) == port:
                    p.unlink()
            except OSError:
                pass
        if not json_out and started is not None:  # also after Ctrl-C / SIGTERM: what the kart heard
            st = emu.stats
            rtcm = (f", RTCM frames received: {st.rtcm.framing.good_frames} good, "
                    f"{st.rtcm.framing.bad_crc_frames} bad CRC"
                    if emu.gnss_port else "")
            env.info(f"stopped after {time.monotonic() - started:.1f} s: {st.commands} serial commands, "
                     f"{sum(st.frames_sent.values())} frames sent, {st.error_frames} error frames{rtcm}")
    return ExitStatus.OK
