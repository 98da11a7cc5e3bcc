"""``av4ev emulate``'s work without a terminal: the emulator's config from the vehicle and track files,
the symlinks to its ptys (made once it runs, removed when it stops), and what it reports.

What is printed stays in :mod:`av4ev_cli.cli.emulate_cmd`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from av4ev_cli.emulate.emulator import Emulator, EmulatorConfig, EmulatorStats, pose_sensors
from av4ev_cli.errors import InputError
from av4ev_cli.resources import SearchPath, open_track, open_vehicle

LINK_OPTIONS = ("--mcs-link", "--slcan-link", "--gnss-link", "--imu-link")  # in the order they are made


@dataclass(frozen=True)
class Faults:
    """The emulator's faults: frame IDs whose subsystem is dead, error frames per second on the bus,
    the fraction of the MCS's serial bytes corrupted, and the fault injector's seed."""

    silence: frozenset[int] = frozenset()
    error_frames_hz: float = 0.0
    corrupt_serial: float = 0.0
    seed: int | None = None


@dataclass(frozen=True)
class PoseOptions:
    """The GNSS receiver and BNO055 to emulate (each on its own pty when True) and how they behave."""

    gnss: bool = False
    imu: bool = False
    track: str = "purdue-gp"
    gnss_heading: str = "hdt"
    gnss_fix: str = "fixed"
    imu_offset_deg: float = 137.0


def emulator_config(vehicle: str, pose: PoseOptions, faults: Faults, channel: str, search: SearchPath,
                    tracks: SearchPath) -> EmulatorConfig:
    """The config of the kart of ``vehicle`` (its actuators drive the plant); with a GNSS or IMU pty the
    kart stands on the start line of ``pose.track``, which gives the GNSS its origin."""
    from av4ev_cli.plant import PlantParams

    veh = open_vehicle(vehicle, search)
    pose_kw: dict = {}
    if pose.gnss or pose.imu:
        pose_kw = pose_sensors(open_track(pose.track, tracks), veh, gnss=pose.gnss, imu=pose.imu,
                               gnss_heading=pose.gnss_heading, imu_heading_offset_deg=pose.imu_offset_deg)
    return EmulatorConfig(params=PlantParams.from_vehicle(veh), channel=channel, silence=faults.silence,
                          error_frames_hz=faults.error_frames_hz, corrupt_serial=faults.corrupt_serial,
                          seed=faults.seed, gnss_fix=pose.gnss_fix, **pose_kw)


@dataclass
class PtyLinks:
    """Symlinks to the emulator's ptys: ``wanted`` maps an option of :data:`LINK_OPTIONS` to its path.

    :meth:`check` before starting refuses a path that exists; :meth:`make` links each to its pty once
    the emulator runs; :meth:`remove` takes away those still pointing at the pty they were made for.
    """

    wanted: dict[str, Path]
    made: list[tuple[Path, str]] = field(default_factory=list)

    def check(self) -> None:
        from av4ev_cli.files import check_output

        for opt, p in self.wanted.items():
            if p.is_symlink() or p.exists():
                raise InputError("exists; refusing to replace it (choose another path or delete it)", f"{opt} {p}")
            check_output(p, where=f"{opt} {p}")

    def make(self, emu: Emulator) -> None:
        ports = {"--mcs-link": emu.mcs_port, "--slcan-link": emu.slcan_port, "--gnss-link": emu.gnss_port,
                 "--imu-link": emu.imu_port}
        for opt, p in self.wanted.items():
            port = ports[opt]
            assert port is not None
            try:
                os.symlink(port, p)
            except OSError as exc:
                raise InputError(f"cannot make the link: {exc.strerror or exc}", f"{opt} {p}") from None
            self.made.append((p, port))

    def remove(self) -> None:
        for p, port in self.made:
            try:
                if p.is_symlink() and os.readlink(p) == port:
                    p.unlink()
            except OSError:
                pass


def ports_summary(emu: Emulator, links: PtyLinks) -> dict:
    """What ``emulate --json`` prints: the ptys, the virtual bus and the links (null when not asked)."""
    def link(opt: str) -> str | None:
        p = links.wanted.get(opt)
        return str(p) if p else None

    return {"mcs_port": emu.mcs_port, "slcan_port": emu.slcan_port, "virtual_channel": emu.channel,
            "mcs_link": link("--mcs-link"), "slcan_link": link("--slcan-link"),
            "gnss_port": emu.gnss_port, "imu_port": emu.imu_port,
            "gnss_link": link("--gnss-link"), "imu_link": link("--imu-link")}


def stopped_line(stats: EmulatorStats, ran_s: float, with_gnss: bool) -> str:
    """What the kart heard, when it stops: serial commands, CAN frames, error frames (and RTCM frames)."""
    rtcm = (f", RTCM frames received: {stats.rtcm.framing.good_frames} good, {stats.rtcm.framing.bad_crc_frames} bad CRC"
            if with_gnss else "")
    return (f"stopped after {ran_s:.1f} s: {stats.commands} serial commands, "
            f"{sum(stats.frames_sent.values())} frames sent, {stats.error_frames} error frames{rtcm}")
