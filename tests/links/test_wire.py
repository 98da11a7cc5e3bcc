"""The device layer's base: listeners (python-can Notifier style), one statistics type, close, and a device
unplugged mid-run (a pty whose other end closes) then plugged back in."""

from __future__ import annotations

import errno
import os
import select
import sys
import threading
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "gnss"))
from _pty_receiver import FakeReceiver, wait_for  # noqa: E402

from av4ev_cli.links.wire import RATE_WINDOW_S, Wire, WireError, WireStats  # noqa: E402


class LineWire(Wire[bytes]):
    """Lines from a pty reached through ``path`` (a symlink, as /dev/serial/by-id/... is); "bad" lines are
    thrown away as bad frames. A read failing (EIO, or nothing from a port that said it was ready: the far
    end hung up) closes the port and opens ``path`` again until it opens."""

    name = "lines"

    def __init__(self, path: Path, clock=time.monotonic) -> None:
        super().__init__(clock)
        self.path = path
        self.fd: int | None = os.open(path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        self.released = 0
        self._buf = b""

    def _run(self) -> None:
        while not self.stopping:
            if self.fd is None:
                self._reopen()
                continue
            ready, _, _ = select.select([self.fd], [], [], 0.02)
            if not ready:
                continue
            try:
                data = os.read(self.fd, 1024)
                if not data:  # ready but nothing: the far end hung up (pyserial says the same)
                    raise OSError(errno.EIO, "device reports readiness to read but returned no data")
            except OSError as exc:
                self._failed(exc)
                os.close(self.fd)
                self.fd = None
                continue
            self._count("bytes_in", len(data))
            *lines, self._buf = (self._buf + data).split(b"\n")
            for line in lines:
                if line == b"bad":
                    self._bad()
                else:
                    self._publish(self.clock(), line)

    def _reopen(self) -> None:
        try:
            self.fd = os.open(self.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError:
            self.wait(0.02)
            return
        self._reconnected()

    def _release(self) -> None:
        self.released += 1
        if self.fd is not None:
            os.close(self.fd)


@pytest.fixture
def device(tmp_path):
    rcv = FakeReceiver(tmp_path / "ttyLINES")
    yield rcv
    rcv.close()


def test_every_listener_hears_every_item_in_order_with_its_arrival_time(device):
    wire = LineWire(device.link)
    a: list[tuple[float, bytes]] = []
    b: list[bytes] = []
    wire.add_listener(lambda t, line: a.append((t, line)))
    wire.add_listener(lambda t, line: b.append(line))
    with wire:
        t0 = time.monotonic()
        device.write(b"one\ntwo\nbad\nthree\n")
        wait_for(lambda: len(b) == 3, 3.0)
    assert [line for _, line in a] == b == [b"one", b"two", b"three"]
    assert all(t0 <= t <= time.monotonic() for t, _ in a) and [t for t, _ in a] == sorted(t for t, _ in a)
    st = wire.stats()
    assert (st.wire, st.frames, st.bad_frames, st.counts["bytes_in"]) == ("lines", 3, 1, 18)
    assert st.last_error is None and st.errors == st.reconnects == st.listener_errors == 0


def test_a_listener_that_raises_is_counted_and_the_others_go_on(device):
    wire = LineWire(device.link)
    heard: list[bytes] = []

    def broken(t: float, line: bytes) -> None:
        raise RuntimeError("a bug in one listener")

    wire.add_listener(broken)
    wire.add_listener(lambda t, line: heard.append(line))
    with wire:
        device.write(b"a\nb\n")
        wait_for(lambda: len(heard) == 2, 3.0)
        assert wire.running
        wire.remove_listener(broken)
        device.write(b"c\n")
        wait_for(lambda: len(heard) == 3, 3.0)
    st = wire.stats()
    assert st.listener_errors == 2 and st.frames == 3 and st.last_error is None  # a listener's bug is no port error


def test_rate_and_age_of_the_last_frame():
    now = [100.0]
    wire = LineWire.__new__(LineWire)  # no device: the counters alone, on a clock the test moves
    Wire.__init__(wire, clock=lambda: now[0])
    wire._started_t = 100.0
    assert wire.stats() == WireStats("lines")  # nothing yet: no rate, no age
    for i in range(21):  # 10 Hz for 2 s
        now[0] = 100.0 + 0.1 * i
        wire._publish(now[0], b"x")
    now[0] += 0.25
    st = wire.stats()
    assert st.frames == 21 and st.age_s == pytest.approx(0.25)
    assert st.rate_hz == pytest.approx(sum(1 for i in range(21) if 100.0 + 0.1 * i > now[0] - RATE_WINDOW_S)
                                       / RATE_WINDOW_S)
    now[0] += 10.0  # silent: the rate falls to 0, the age grows
    st = wire.stats()
    assert st.rate_hz == 0.0 and st.age_s == pytest.approx(10.25)
    assert st.as_json()["rate_hz"] == 0.0 and st.as_json()["age_s"] == pytest.approx(10.25)


def test_close_stops_the_reader_and_releases_the_device_once(device):
    wire = LineWire(device.link)
    wire.start()
    assert wire.started and wire.running
    wire.close()
    assert not wire.running and wire.released == 1
    wire.close()  # a second close does nothing
    assert wire.released == 1
    never = LineWire(device.link)  # opened, never started: closing releases it
    never.close()
    assert never.released == 1 and not never.started


def test_a_device_unplugged_mid_run_is_the_last_error_and_plugged_back_a_reconnect(device):
    wire = LineWire(device.link)
    heard: list[bytes] = []
    errors: list[Exception] = []
    wire.add_listener(lambda t, line: heard.append(line), errors.append)
    with wire:
        device.write(b"before\n")
        wait_for(lambda: heard == [b"before"], 3.0)
        device.unplug()  # the USB cable pulled out: the far end of the pty closes
        wait_for(lambda: wire.stats().last_error is not None, 3.0)
        st = wire.stats()
        assert st.last_error.startswith("OSError: ") and st.errors == 1 and st.reconnects == 0
        assert len(errors) == 1 and isinstance(errors[0], OSError) and errors[0].errno == errno.EIO
        assert wire.running  # the reader lives on, trying the port again
        device.replug()
        wait_for(lambda: wire.stats().reconnects == 1, 3.0)
        device.write(b"after\n")
        wait_for(lambda: heard == [b"before", b"after"], 3.0)
    st = wire.stats()
    assert st.frames == 2 and st.reconnects == 1 and st.errors == 1  # the last error is kept after the reconnect


def test_a_reader_that_dies_keeps_why_and_a_message_reaches_the_error_listeners():
    class Dying(Wire[int]):
        name = "dying"

        def _run(self) -> None:
            self._failed("the receiver's port lost; reconnecting")  # a message, not an exception
            raise ValueError("nobody expected this")

    wire = Dying()
    errors: list[Exception] = []
    done = threading.Event()
    wire.add_listener(lambda t, x: None, lambda exc: (errors.append(exc), done.set()))
    wire.start()
    wait_for(lambda: not wire.running, 3.0)
    wire.close()
    assert isinstance(wire.crash, ValueError)
    assert wire.stats().last_error == "ValueError: nobody expected this" and wire.stats().errors == 2
    assert isinstance(errors[0], WireError) and str(errors[0]) == "the receiver's port lost; reconnecting"
    assert isinstance(errors[1], ValueError)
