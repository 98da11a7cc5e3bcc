"""The BNO055 UART register protocol: requests, responses, garbage, and the emulated chip answering them."""

from __future__ import annotations

import math

import pytest

from av4ev_cli.emulate.bno055_emulator import Bno055Emulator
from av4ev_cli.links import bno055_protocol as b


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
