"""A pty standing in for a GNSS receiver on a serial port (shared by the serial-port tests)."""

from __future__ import annotations

import contextlib
import os
import time
import tty
from pathlib import Path


class FakeReceiver:
    """A pty whose slave is the 'serial port', reached through a symlink like /dev/serial/by-id/...

    ``unplug()`` closes the master (reads on the slave fail like a USB receiver pulled out);
    ``replug()`` makes a new pty and points the symlink at it.
    """

    def __init__(self, link: Path):
        self.link = link
        self._new()

    def _new(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if self.link.is_symlink():
            self.link.unlink()
        self.link.symlink_to(os.ttyname(self.slave))

    def write(self, data: bytes, pause_s: float = 0.004):
        for i in range(0, len(data), 512):
            os.write(self.master, data[i:i + 512])
            time.sleep(pause_s)

    def unplug(self):
        os.close(self.master)
        os.close(self.slave)

    def replug(self):
        self._new()

    def close(self):
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


def fds_on(tty_name: str) -> int:
    """How many descriptors of this process are open on ``tty_name`` (ours plus the recorder's)."""
    n = 0
    for fd in os.listdir("/proc/self/fd"):
        with contextlib.suppress(OSError):
            n += os.readlink(f"/proc/self/fd/{fd}") == tty_name
    return n


def wait_for(cond, timeout_s: float = 10.0):
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.01)


def feed_when_open(rcv: FakeReceiver, data: bytes) -> None:
    """Wait until the command has opened the port, then write ``data``."""
    name = os.ttyname(rcv.slave)
    wait_for(lambda: fds_on(name) >= 2)  # the command has opened the port...
    time.sleep(0.1)  # ...and flushed its input (pyserial does on open)
    rcv.write(data)
