"""The BNO055 link against the emulated chip on a pty: checked once when opened, polled on a schedule, a
pulled cable counted (no samples, nothing raised), a wrong chip or no chip refused with the option named."""

from __future__ import annotations

import math
import os
import threading
import time

import pytest

from av4ev_cli.emulate.bno055_emulator import Bno055Emulator
from av4ev_cli.errors import InputError
from av4ev_cli.links import bno055_protocol as b
from av4ev_cli.links.imu_link import ImuLink


class _Pty:
    """The emulated chip answering on the master end of a pty, in a thread."""

    def __init__(self, emu: Bno055Emulator) -> None:
        import tty

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.name = os.ttyname(self.slave)
        self.emu = emu
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        import select

        while not self.stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.02)
            if r:
                try:
                    out = self.emu.feed(os.read(self.master, 256))
                except OSError:
                    return
                if out:
                    os.write(self.master, out)

    def close(self) -> None:
        self.stop.set()
        self.th.join(1)
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def chip():
    made: list[_Pty] = []

    def _make(**kw) -> tuple[Bno055Emulator, _Pty]:
        emu = Bno055Emulator(**kw)
        made.append(_Pty(emu))
        return emu, made[-1]

    yield _make
    for pty in made:
        pty.close()


def test_polls_heading_and_rate_at_50_hz_and_survives_silence(chip):
    emu, pty = chip(heading_offset_deg=200.0)
    emu.yaw_rad, emu.yaw_rate_radps = 0.5, 0.25
    got: list[tuple[float, b.Motion]] = []
    t0 = time.monotonic()
    link = ImuLink(pty.name, lambda: time.monotonic() - t0, rate_hz=50.0)
    link.add_listener(lambda t, m: got.append((t, m)))
    try:
        assert link.mode_ok and emu.regs[b.OPR_MODE] == b.MODE_IMU  # set once, when opened
        assert link.read_calibration() == (3, 3, 0, 0)
        link.start()
        time.sleep(0.6)
        n = len(got)
        assert 20 <= n <= 32  # 50 Hz
        m = got[-1][1]
        assert m.heading_deg == pytest.approx((200.0 - math.degrees(0.5)) % 360, abs=0.07)
        assert m.yaw_rate_radps == pytest.approx(0.25, abs=0.002)
        assert link.read_calibration() == (3, 3, 0, 0)  # while it polls: one transaction at a time
        emu.silent = True  # a pulled cable: timeouts are counted, nothing raised, no samples
        time.sleep(0.3)
        k = len(got)
        time.sleep(0.3)
        st = link.stats()
        assert len(got) == k and st.counts["timeouts"] > 3 and st.bad_frames > 3 and link.running
        assert st.last_error is None  # a silent chip is no port failure
        emu.silent = False
        time.sleep(0.3)
        assert len(got) > k  # back
        assert link.stats().frames == len(got) and all(b2[0] >= a1[0] for a1, b2 in zip(got, got[1:], strict=False))
    finally:
        link.close()


def test_a_wrong_chip_or_none_is_refused_with_the_option_named(chip):
    emu, pty = chip()
    emu.regs[b.CHIP_ID] = 0x55
    with pytest.raises(InputError, match="chip id 0x55, a BNO055 reads 0xA0") as e:
        ImuLink(pty.name, where="--imu-port")
    assert e.value.where == "--imu-port"
    emu.silent = True
    with pytest.raises(InputError, match=r"no answer from the BNO055 \(chip id register\)"):
        ImuLink(pty.name)
    assert emu.requests == 1 + 3  # the wrong chip answered at once; the silent one was asked three times


def test_a_mode_refused_is_kept_for_the_caller(chip):
    emu, pty = chip()
    emu.feed_orig = emu.feed

    def no_writes(data: bytes) -> bytes:  # the chip answers reads but refuses every write
        if len(data) >= 2 and data[0] == b.START and data[1] == b.WRITE:
            return bytes((b.STATUS, 0x03))
        return emu.feed_orig(data)

    emu.feed = no_writes  # type: ignore[method-assign]
    link = ImuLink(pty.name)
    try:
        assert not link.mode_ok
        with pytest.raises(InputError, match="did not accept the operating mode"):
            link.require_mode()
    finally:
        link.close()


def test_a_port_that_fails_is_the_links_last_error(chip):
    _, pty = chip()
    link = ImuLink(pty.name, rate_hz=100.0)
    link.start()
    try:
        time.sleep(0.1)
        link.port.close()  # the adapter is gone: every poll raises
        time.sleep(0.3)
        st = link.stats()
        assert st.last_error is not None and st.errors >= 2 and link.running  # counted, the reader goes on
    finally:
        link.close()
