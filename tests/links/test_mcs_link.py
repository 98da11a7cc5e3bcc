"""The MCS link against the emulated MCS on a pty: reports to the listeners, commands heard by the MCS, corrupt
frames counted, and a port that goes away: write never raises, send does, lost after LOST_AFTER failures."""

from __future__ import annotations

import os
import time
import tty

import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links import mcs_protocol
from av4ev_cli.links.mcs_link import LOST_AFTER, McsLink


def wait_for(cond, timeout_s: float = 3.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def test_reports_reach_the_listeners_stamped_and_counted(kart):
    emu = kart()
    link = McsLink(emu.mcs_port)
    got: list[tuple[float, mcs_protocol.Report]] = []
    link.add_listener(lambda t, rep: got.append((t, rep)))
    link.discard_input()
    with link:
        time.sleep(1.0)
    kinds = [rep.kind for _, rep in got]
    assert 15 <= kinds.count("info") <= 25 and 7 <= kinds.count("cmmd") <= 13  # 20 Hz and 10 Hz
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    st = link.stats()
    assert st.wire == "mcs" and st.frames == len(got) and st.bad_frames == 0 and st.last_error is None
    assert st.counts["info"] == kinds.count("info") and st.counts["bytes_in"] >= 35 * len(got)
    assert 20.0 <= st.rate_hz <= 40.0 and st.age_s is not None and st.age_s < 0.3


def test_commands_reach_the_mcs_and_the_steer_is_clamped(kart):
    emu = kart()
    link = McsLink(emu.mcs_port)
    with link:
        link.send(12.5, 1.25)
        wait_for(lambda: emu.stats.commands == 1)
        assert (emu.command.steer_deg, emu.command.speed_mps) == (12.5, 1.25)
        link.write(400.0, 0.0)  # beyond the plausible range: clamped, not refused
        wait_for(lambda: emu.stats.commands == 2)
        assert emu.command.steer_deg == mcs_protocol.MAX_ABS_STEER_DEG
        echoes: list[mcs_protocol.Report] = []
        link.add_listener(lambda t, rep: echoes.append(rep) if rep.kind == "cmmd" else None)
        wait_for(lambda: len(echoes) >= 2)  # the MCS echoes what it heard
        assert echoes[-1].speed_mps == 0.0
    assert link.sent == 2 and link.stats().counts["sent"] == 2


def test_corrupt_frames_are_bad_frames(kart):
    emu = kart(corrupt_serial=0.01, seed=4)  # about 30 % of the 35-byte reports
    link = McsLink(emu.mcs_port)
    with link:
        time.sleep(1.0)
    st = link.stats()
    assert st.bad_frames > 0 and st.frames > 10
    assert st.bad_frames == link.decoder.stats.corrupt and st.frames == link.decoder.stats.frames


def test_a_port_that_goes_away_is_lost_after_five_failures():
    master, slave = os.openpty()
    tty.setraw(slave)
    link = McsLink(os.ttyname(slave))
    os.close(slave)
    link.start()
    try:
        os.close(master)  # the emulator ended: reads and writes fail from now on
        for _ in range(LOST_AFTER):
            link.write(0.0, 0.0)  # never raises
        wait_for(lambda: link.lost is not None)
        with pytest.raises(Exception):  # noqa: B017 - pyserial's SerialException or an OSError, as the port says
            link.send(0.0, 0.0)
        st = link.stats()
        assert st.last_error is not None and st.errors >= LOST_AFTER and st.counts["write_errors"] >= 1
        assert link.lost.split(":")[0] in ("SerialException", "SerialTimeoutException", "OSError")
    finally:
        link.close()


def test_a_bad_port_is_an_input_error_naming_the_option():
    with pytest.raises(InputError) as e:
        McsLink("/nonexistent/tty", where="--mcs-port")
    assert e.value.where == "--mcs-port" and "No such file or directory" in str(e.value)
