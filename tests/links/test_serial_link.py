"""The one serial opener: what it says for devices that are not there or not serial ports."""

from __future__ import annotations

import os

import pytest

from av4ev_cli.errors import InputError
from av4ev_cli.serial_port import open_serial


@pytest.mark.parametrize("device, says", [
    ("/nonexistent/tty", "No such file or directory"),
    ("/dev/null", "not a serial port"),
])
def test_bad_devices_are_one_line_naming_the_option(device, says):
    with pytest.raises(InputError) as e:
        open_serial(device, 115200, "--mcs-port")
    assert e.value.where == "--mcs-port" and says in str(e.value) and device in str(e.value)
    assert str(e.value).count("[Errno") == 0


def test_a_pty_opens_and_a_bad_baud_is_named():
    master, slave = os.openpty()
    try:
        port = open_serial(os.ttyname(slave), 115200, "--gnss-port", timeout_s=0)
        port.close()
        with pytest.raises(InputError) as e:
            open_serial(os.ttyname(slave), 0, "--gnss-port")
        assert e.value.where == "baud"
    finally:
        os.close(master)
        os.close(slave)
