"""The listening window on the emulated kart: only neutral goes to the MCS, at 10 Hz, and it is the last word;
every link is closed after; an opening error closes what was already open."""

from __future__ import annotations

import os
import time

import pytest
from conftest import kart_config

from av4ev_cli.errors import InputError
from av4ev_cli.preflight.listening import NEUTRAL_PERIOD_S, Listening
from av4ev_cli.preflight.run import PreflightConfig


def fds_on(path: str) -> int:
    real = os.path.realpath(path)
    n = 0
    for fd in os.listdir("/proc/self/fd"):
        try:
            n += os.readlink(f"/proc/self/fd/{fd}") == real
        except OSError:
            continue
    return n


def test_only_neutral_goes_out_at_10_hz_and_it_is_the_last_word(kart):
    emu = kart(**kart_config(pose=True, slcan_pty=False, seed=5))
    emu.command = type(emu.command)(15.0, 2.0)  # what the MCS held before: another program's command
    heard = Listening.open(PreflightConfig(mcs_port=emu.mcs_port, gnss_port=emu.gnss_port, imu_port=emu.imu_port))
    t0 = time.monotonic()
    try:
        heard.listen(1.0)
    finally:
        heard.close()
    assert 0.95 < time.monotonic() - t0 < 1.6
    assert 1.0 / NEUTRAL_PERIOD_S - 2 <= emu.stats.commands <= 1.0 / NEUTRAL_PERIOD_S + 3  # the last word included
    assert (emu.command.steer_deg, emu.command.speed_mps) == (0.0, 0.0)
    assert heard.mcs is not None and heard.mcs.echoes and all(e == (0.0, 0.0) for e in heard.mcs.echoes)
    assert 15 <= len(heard.mcs.info_speeds) <= 25 and heard.mcs.stats is not None and heard.mcs.error is None
    assert heard.gnss is not None and 8 <= len(heard.gnss.obs.fixes) <= 12 and heard.gnss.obs.headings >= 8
    assert all(0.0 <= t <= 1.1 for t, _ in heard.gnss.obs.fixes)  # seconds into the window
    assert heard.imu is not None and heard.imu.mode_ok and heard.imu.calibration == (3, 3, 0, 0)
    assert 15 <= len(heard.imu.rates) <= 22  # 20 Hz
    for port in (emu.mcs_port, emu.gnss_port, emu.imu_port):
        assert fds_on(port) == 1, port  # only the emulator's own end is still open


def test_an_opening_error_closes_the_links_already_open(kart):
    emu = kart()
    with pytest.raises(InputError) as e:
        Listening.open(PreflightConfig(mcs_port=emu.mcs_port, imu_port=emu.mcs_port))  # the MCS is no BNO055
    assert e.value.where == "imu_port" and "chip id" in str(e.value)
    assert fds_on(emu.mcs_port) == 1
    assert emu.stats.commands == 0  # nothing was sent
    with pytest.raises(InputError) as e:
        Listening.open(PreflightConfig(gpsd="127.0.0.1:1"))
    assert e.value.where == "gpsd"  # the source's "server", named as preflight names it
