"""An emulator running in a thread of the test process (virtual bus in-process, ptys for serial/SLCAN)."""

from __future__ import annotations

import threading

import pytest

from av4ev_cli.emulate.kart import Emulator, EmulatorConfig
from av4ev_cli.links.dbc import load_dbc


@pytest.fixture
def kart():
    started: list[tuple[Emulator, threading.Event, threading.Thread]] = []

    def _start(**kw) -> Emulator:
        emu = Emulator(EmulatorConfig(**kw), load_dbc())
        emu.start()
        stop = threading.Event()
        th = threading.Thread(target=emu.run, args=(stop,), daemon=True)
        th.start()
        started.append((emu, stop, th))
        return emu

    yield _start
    for emu, stop, th in started:
        stop.set()
        th.join(5)
        emu.close()
