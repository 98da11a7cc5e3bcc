"""The BNO055 UART register protocol: requests, responses, garbage, timeouts, and the emulated chip on a pty."""

from __future__ import annotations

import math
import os
import threading
import time

import pytest

from av4ev_cli.emulate.bno055_emulator import Bno055Emulator
from av4ev_cli.links import bno055 as b


def test_requests_are_the_datasheet_bytes():
    assert b.read_request(0x00, 1) == bytes([0xAA, 0x01, 0x00, 0x01])
    assert b.write_request(0x3D, bytes([0x08])) == bytes([0xAA, 0x00, 0x3D, 0x01, 0x08])
    with pytest.raises(ValueError):
        b.read_request(0x14, 0)
    with pytest.raises(ValueError):
        b.read_request(0x80, 1)


def test_motion_round_trip_in_sixteenths():
    data = b.encode_motion(359.9375, -2.5, 1.0, (0.0, -1.0, 90.0625))
    m = b.decode_motion(data)
    assert m.heading_deg == pytest.approx(359.9375)
    assert (m.roll_deg, m.pitch_deg) == (-2.5, 1.0)
    assert m.gyr_dps == (0.0, -1.0, 90.0625)
    assert m.yaw_rate_radps == pytest.approx(math.radians(90.0625))
    assert b.decode_motion(bytes([0x10, 0x00] * 6)).heading_deg == 1.0  # 16 LSB = 1 degree


def test_decoder_any_chunking_and_garbage():
    stream = b"\x00\x13\xff" + bytes([0xBB, 0x01, 0xA0]) + b"\x42" + bytes([0xEE, 0x01]) + bytes([0xEE, 0x07])
    d = b.ResponseDecoder()
    got = []
    for i in range(len(stream)):
        got += d.feed(stream[i:i + 1])
    assert [r.data for r in got] == [b"\xa0", None, None]
    assert got[1].ok and got[1].status == b.WRITE_SUCCESS
    assert not got[2].ok and got[2].error == "BUS_OVER_RUN_ERROR"
    assert d.skipped == 4
    # a bogus length after 0xBB (0 or > 128) is garbage, not a response
    assert b.ResponseDecoder().feed(bytes([0xBB, 0x00, 0xEE, 0x01])) == [b.Response(None, 0x01)]


def test_emulator_answers_reads_writes_and_errors():
    emu = Bno055Emulator(heading_offset_deg=30.0)
    dec = b.ResponseDecoder()
    assert dec.feed(emu.feed(b.read_request(b.CHIP_ID, 1))) == [b.Response(b"\xa0")]
    assert dec.feed(emu.feed(b.write_request(b.OPR_MODE, b"\x08")))[0].ok
    assert emu.regs[b.OPR_MODE] == b.MODE_IMU
    assert dec.feed(emu.feed(b.write_request(b.CHIP_ID, b"\x00")))[0].error == "REGMAP_WRITE_DISABLED"
    assert dec.feed(emu.feed(b"\x55"))[0].error == "WRONG_START_BYTE"
    assert dec.feed(emu.feed(bytes([0xAA, 0x01, 0x7F, 0x02])))[0].error == "REGMAP_INVALID_ADDRESS"
    emu.yaw_rad, emu.yaw_rate_radps = math.radians(10.0), math.radians(-5.0)
    m = b.decode_motion(dec.feed(emu.feed(b.read_request(b.GYR_DATA, 12)))[0].data)
    assert m.heading_deg == pytest.approx(20.0, abs=1 / 16)  # offset 30 - yaw 10, clockwise
    assert m.yaw_rate_radps == pytest.approx(math.radians(-5.0), abs=0.002)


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


def test_reader_polls_heading_and_rate_at_50_hz_and_survives_silence():
    emu = Bno055Emulator(heading_offset_deg=200.0)
    emu.yaw_rad, emu.yaw_rate_radps = 0.5, 0.25
    pty = _Pty(emu)
    got: list[tuple[float, b.Motion]] = []
    t0 = time.monotonic()
    rd = b.ImuReader(pty.name, lambda: time.monotonic() - t0, lambda t, m: got.append((t, m)), rate_hz=50.0)
    try:
        rd.check()
        assert emu.regs[b.OPR_MODE] == b.MODE_IMU
        assert rd.dev.calibration() == (3, 3, 0, 0)
        rd.start()
        time.sleep(0.6)
        n = len(got)
        assert 20 <= n <= 32  # 50 Hz
        m = got[-1][1]
        assert m.heading_deg == pytest.approx((200.0 - math.degrees(0.5)) % 360, abs=0.07)
        assert m.yaw_rate_radps == pytest.approx(0.25, abs=0.002)
        emu.silent = True  # a pulled cable: timeouts are counted, nothing raised, no samples
        time.sleep(0.3)
        k = len(got)
        time.sleep(0.3)
        assert len(got) == k and rd.dev.timeouts > 3 and rd._thread.is_alive()
        emu.silent = False
        time.sleep(0.3)
        assert len(got) > k  # back
    finally:
        rd.close()
        pty.close()


def test_check_refuses_a_wrong_chip():
    emu = Bno055Emulator()
    emu.regs[b.CHIP_ID] = 0x55
    pty = _Pty(emu)
    rd = b.ImuReader(pty.name, time.monotonic, lambda t, m: None)
    try:
        with pytest.raises(ValueError, match="0xA0"):
            rd.check()
    finally:
        rd.close()
        pty.close()
