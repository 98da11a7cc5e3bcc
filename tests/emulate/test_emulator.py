"""The software kart: serial commands to 0x100 via the speed law, feedback rates, faults, the SLCAN adapter."""

from __future__ import annotations

import math
import os
import time
import tty

import can
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from av4ev_cli.emulate.slcan import SlcanAdapter
from av4ev_cli.links import mcs_protocol
from av4ev_cli.links.can_bus import open_bus
from av4ev_cli.links.dbc import load_dbc

SPEC = load_dbc()


def collect(bus, seconds, ser=None, serial_bytes=None):
    """Frames from ``bus`` for ``seconds``; also reads ``ser`` into the bytearray ``serial_bytes``."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = bus.recv(0.01)
        if m is not None:
            out.append(m)
        if ser is not None:
            serial_bytes += ser.read(4096)
    return out


def last_signals(frames, fid):
    return SPEC.decode(fid, bytes([f for f in frames if f.arbitration_id == fid][-1].data))


def test_serial_commands_become_0x100_by_the_speed_law_and_are_kept_when_silent(kart):
    emu = kart()
    mon = can.Bus(interface="virtual", channel=emu.channel)
    ser = serial.Serial(emu.mcs_port, 115200, timeout=0)
    try:
        ser.write(mcs_protocol.encode_command(-20.0, 2.0))
        got = bytearray()
        frames = collect(mon, 1.5, ser, got)  # then the laptop goes silent: the MCS keeps the command
        cmd = last_signals(frames, 0x100)
        assert cmd["SteerCmd"] == -20 and cmd["Direction"] == 1 and cmd["BrakeCmd"] == 0
        # v_meas close to 2 m/s after 1.5 s: throttle ~ 0.15 * 0 + 0.15 * 2 = 30 %
        assert 28 <= cmd["ThrottleCmd"] <= 40
        assert last_signals(frames, 0x103)["SteerShaftAngle"] == -20
        assert last_signals(frames, 0x104)["HandWheelAngle"] in (-20, -19)  # (int) of -19.99.. + 55 truncates
        assert 1.7 <= last_signals(frames, 0x101)["Speed"] <= 2.1
        n = {fid: sum(1 for f in frames if f.arbitration_id == fid) for fid in range(0x100, 0x105)}
        assert 26 <= n[0x100] <= 34 and all(6 <= n[f] <= 9 for f in range(0x101, 0x105))
        dec = mcs_protocol.ReportDecoder()
        reports = dec.feed(bytes(got))
        kinds = [r.kind for r in reports]
        assert kinds.count("info") >= 25 and 1.6 <= kinds.count("info") / kinds.count("cmmd") <= 2.4  # 20 Hz, 10 Hz
        cm = [r for r in reports if r.kind == "cmmd"][-1]
        assert cm.steer_rad == pytest.approx(math.radians(-20), abs=0.006) and cm.speed_mps == 2.0
        assert dec.stats.corrupt == 0
        # asked to stop from 2 m/s: err = -2 < -1.5 -> the MCS brakes (2 - 1.5) * 75 = 37 psi at first
        ser.write(mcs_protocol.encode_command(0.0, 0.0))
        frames = collect(mon, 0.12)
        assert any(SPEC.decode(0x100, bytes(f.data))["BrakeCmd"] > 0 for f in frames if f.arbitration_id == 0x100)
    finally:
        ser.close()
        mon.shutdown()


def test_silence_error_frames_and_serial_corruption(kart):
    emu = kart(silence=frozenset({0x102}), error_frames_hz=50.0, corrupt_serial=0.05, seed=1)
    mon = can.Bus(interface="virtual", channel=emu.channel)
    ser = serial.Serial(emu.mcs_port, 115200, timeout=0)
    try:
        got = bytearray()
        frames = collect(mon, 1.0, ser, got)
        ids = {f.arbitration_id for f in frames if not f.is_error_frame}
        assert 0x102 not in ids and {0x100, 0x101, 0x103, 0x104} <= ids
        assert sum(f.is_error_frame for f in frames) >= 30
        dec = mcs_protocol.ReportDecoder()
        good = dec.feed(bytes(got))
        assert good and (dec.stats.corrupt > 0 or dec.stats.skipped_bytes > 0)
        assert emu.stats.serial_bytes_corrupted > 0
    finally:
        ser.close()
        mon.shutdown()


def test_slcan_adapter_across_python_can(kart):
    emu = kart()
    bus = open_bus("slcan", emu.slcan_port, 50000)
    try:
        frames = collect(bus, 0.6)
        assert {f.arbitration_id for f in frames} >= {0x100, 0x101}
        # the laptop sends through the adapter: the subsystems act on it (a --direct self-test)
        bus.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes([75, 0, 0, 1])))
        time.sleep(0.02)
        assert emu.actuators.steer_deg in (20.0, 0.0)  # the MCS's own 0x100 may come in between
        assert emu.slcan is not None and emu.slcan.stats.frames_in == 1
    finally:
        bus.shutdown()


def test_slcan_wrong_bitrate_hears_nothing(kart):
    emu = kart()
    bus = open_bus("slcan", emu.slcan_port, 500000)
    try:
        assert collect(bus, 0.5) == []
    finally:
        bus.shutdown()


class _FakeBus:
    def __init__(self):
        self.sent = []

    def send(self, m):
        self.sent.append(m)

    def recv(self, timeout=None):
        return None


def test_slcan_command_set_and_garbage():
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    fake = _FakeBus()
    ad = SlcanAdapter(master, fake)
    try:
        assert ad.handle(b"V") == b"V1013\r"
        assert ad.handle(b"S2") == b"\r" and ad.bitrate == 50000
        assert ad.handle(b"t1004370000") == b"\a"  # not open yet
        assert ad.handle(b"O") == b"\r" and ad.in_sync
        assert ad.handle(b"S6") == b"\a"  # no bitrate change while open
        assert ad.handle(b"t10043700000") == b"\a"  # odd payload length
        assert ad.handle(b"tXYZ400000000") == b"\a"
        assert ad.handle(b"t100437000000") == b"z\r"
        assert fake.sent[-1].arbitration_id == 0x100 and bytes(fake.sent[-1].data) == bytes([0x37, 0, 0, 0])
        assert ad.handle(b"T1ABCDEF020102") == b"Z\r" and fake.sent[-1].is_extended_id
        assert ad.handle(b"\xff\xfe") == b"\a"
        os.write(slave, b"garbage\rV\r" + bytes(range(256)) + b"\r")
        ad.poll()
        assert os.read(slave, 100).startswith(b"\aV1013\r")
        assert ad.stats.bad_commands >= 6
    finally:
        os.close(master)
        os.close(slave)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=40))
def test_fuzz_slcan_commands_never_raise(line):
    fake = _FakeBus()
    ad = SlcanAdapter(-1, fake)
    ad.handle(b"O")
    answer = ad.handle(line.replace(b"\r", b""))
    assert answer in (b"\r", b"\a", b"z\r", b"Z\r") or answer[:1] in b"VvNF"
    assert len(fake.sent) <= 1
