"""``av4ev emulate``'s core (emulate/launch.py): the config from the files, the pty symlinks, the stop line."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from av4ev_cli.emulate.emulator import Emulator, EmulatorStats
from av4ev_cli.emulate.launch import (
    Faults,
    PoseOptions,
    PtyLinks,
    emulator_config,
    ports_summary,
    stopped_line,
)
from av4ev_cli.errors import InputError
from av4ev_cli.links.dbc import load_dbc
from av4ev_cli.resources import Kind, SearchPath

REPO = Path(__file__).resolve().parents[2]


def _search(kind: Kind, tmp_path: Path) -> SearchPath:
    """The shipped files only (nothing in ``tmp_path``, no user folder)."""
    return SearchPath.default(kind, tmp_path, tmp_path / "no-config")


def test_the_config_comes_from_the_vehicle_and_the_track(tmp_path):
    cal, tracks = _search("calibrations", tmp_path), _search("tracks", tmp_path)
    plain = emulator_config("av4ev-gokart", PoseOptions(), Faults(frozenset({0x101}), 2.0, 0.1, 7), "bus", cal, tracks)
    assert (plain.silence, plain.error_frames_hz, plain.corrupt_serial, plain.seed) == (frozenset({0x101}), 2.0, 0.1, 7)
    assert plain.channel == "bus" and not plain.gnss_pty and not plain.imu_pty and plain.origin is None
    pose = emulator_config("av4ev-gokart", PoseOptions(gnss=True, imu=True, gnss_heading="hrp", gnss_fix="rtcm",
                                                       imu_offset_deg=-20.0), Faults(), "", cal, tracks)
    assert pose.gnss_pty and pose.imu_pty and pose.origin is not None  # purdue-gp's origin
    assert (pose.gnss_heading, pose.gnss_fix, pose.imu_heading_offset_deg) == ("hrp", "rtcm", -20.0)
    assert pose.params == plain.params and pose.start_pose != (0.0, 0.0, 0.0)  # on the start line
    with pytest.raises(InputError):
        emulator_config("no-such-vehicle", PoseOptions(), Faults(), "", cal, tracks)


def test_links_refuse_what_exists_and_remove_only_their_own(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("x")
    with pytest.raises(InputError) as exc:
        PtyLinks({"--mcs-link": tmp_path / "mcs", "--slcan-link": taken}).check()
    assert exc.value.where == f"--slcan-link {taken}" and "refusing to replace" in exc.value.detail
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    with pytest.raises(InputError):
        PtyLinks({"--imu-link": dangling}).check()

    emu = Emulator(emulator_config("av4ev-gokart", PoseOptions(gnss=True), Faults(), "",
                                   _search("calibrations", tmp_path), _search("tracks", tmp_path)), load_dbc())
    links = PtyLinks({"--mcs-link": tmp_path / "mcs", "--gnss-link": tmp_path / "gnss"})
    links.check()
    emu.start()
    try:
        links.make(emu)
        assert os.readlink(tmp_path / "mcs") == emu.mcs_port and os.readlink(tmp_path / "gnss") == emu.gnss_port
        summary = ports_summary(emu, links)
        assert summary == {"mcs_port": emu.mcs_port, "slcan_port": emu.slcan_port, "virtual_channel": emu.channel,
                           "mcs_link": str(tmp_path / "mcs"), "slcan_link": None, "gnss_port": emu.gnss_port,
                           "imu_port": None, "gnss_link": str(tmp_path / "gnss"), "imu_link": None}
        (tmp_path / "gnss").unlink()
        (tmp_path / "gnss").symlink_to(tmp_path / "someone-else")  # replaced meanwhile: not ours to remove
        with pytest.raises(InputError, match="cannot make the link"):
            PtyLinks({"--slcan-link": tmp_path / "mcs"}).make(emu)
    finally:
        emu.close()
        links.remove()
    assert not (tmp_path / "mcs").is_symlink() and (tmp_path / "gnss").is_symlink()


def test_the_stop_line_says_what_the_kart_heard():
    st = EmulatorStats(commands=12, frames_sent={0x101: 40, 0x102: 2}, error_frames=1)
    assert stopped_line(st, 2.04, with_gnss=False) == ("stopped after 2.0 s: 12 serial commands, 42 frames sent, "
                                                       "1 error frames")
    st.rtcm.framing.good_frames, st.rtcm.framing.bad_crc_frames = 5, 1
    assert stopped_line(st, 2.04, with_gnss=True).endswith(", RTCM frames received: 5 good, 1 bad CRC")
