"""The CAN link on python-can's virtual bus and on an SLCAN pty: frames to the listeners, error frames counted
as bad, frames sent, and an adapter unplugged (its pty closed): the errors reach the error listeners."""

from __future__ import annotations

import contextlib
import os
import threading
import time
import tty
import uuid

import can
import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.links.can_link import CanLink


def wait_for(cond, timeout_s: float = 3.0) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


@pytest.fixture
def channel():
    return f"av4ev-test-{uuid.uuid4().hex[:8]}"


def test_frames_and_error_frames_reach_the_listeners(channel):
    other = can.Bus(interface="virtual", channel=channel)
    link = CanLink("virtual", channel)
    got: list[tuple[float, can.Message]] = []
    link.add_listener(lambda t, msg: got.append((t, msg)))
    try:
        with link:
            for i in range(5):
                other.send(can.Message(arbitration_id=0x101, data=bytes([i]), is_extended_id=False))
            other.send(can.Message(arbitration_id=0x20, is_error_frame=True, is_extended_id=False, dlc=8,
                                   data=bytes(8)))
            wait_for(lambda: len(got) == 6)
    finally:
        other.shutdown()
    assert [m.data[0] for _, m in got[:5]] == [0, 1, 2, 3, 4] and got[5][1].is_error_frame
    assert [t for t, _ in got] == sorted(t for t, _ in got)
    st = link.stats()
    assert st.wire == "can" and st.frames == 6 and st.bad_frames == 1 and st.errors == 0


def test_a_frame_sent_reaches_the_bus_and_is_not_heard_back(channel):
    other = can.Bus(interface="virtual", channel=channel)
    link = CanLink("virtual", channel)
    heard: list[can.Message] = []
    link.add_listener(lambda t, msg: heard.append(msg))
    try:
        with link:
            link.send(can.Message(arbitration_id=0x100, data=bytes(8), is_extended_id=False))
            msg = other.recv(1.0)
            time.sleep(0.1)
    finally:
        other.shutdown()
    assert msg is not None and msg.arbitration_id == 0x100
    assert heard == [] and link.stats().counts["sent"] == 1  # own frames are not received back


def test_an_slcan_adapter_unplugged_is_counted_and_heard_by_the_error_listeners():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    link = CanLink("slcan", path)
    os.close(slave)
    frames: list[can.Message] = []
    errors: list[Exception] = []
    link.add_listener(lambda t, msg: frames.append(msg), errors.append)

    def adapter() -> None:
        for _ in range(5):
            with contextlib.suppress(OSError):
                os.write(master, b"t1011AB\r")
            time.sleep(0.02)
        os.close(master)  # unplugged: reads fail from now on

    th = threading.Thread(target=adapter, daemon=True)
    try:
        with link:
            th.start()
            wait_for(lambda: len(errors) >= 15, 5.0)
            assert link.running  # it keeps trying (and pauses between tries), the monitor decides
    finally:
        th.join(2)
    assert len(frames) == 5 and all(m.arbitration_id == 0x101 and m.data == b"\xab" for m in frames)
    st = link.stats()
    assert st.errors >= 15 and st.last_error is not None and st.frames == 5


def test_a_bad_interface_names_it():
    with pytest.raises(InputError) as e:
        CanLink("nonsense", None)
    assert e.value.where == "interface"
