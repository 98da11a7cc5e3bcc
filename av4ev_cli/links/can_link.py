"""The CAN bus (python-can), read in the link's thread; frames out through :meth:`CanLink.send`.

:class:`CanLink` opens the bus with :func:`av4ev_cli.links.can_bus.open_bus` (InputErrors naming
``interface``, ``channel``, ``bitrate``, ``sample_point``) and hands every frame it receives
(data and error frames, as python-can gives them) to the listeners, stamped (the link's clock)
on arrival; the frame keeps the bus's own ``timestamp``. A reception error (an unparseable SLCAN
line, a device gone) goes to the error listeners (the monitor counts it as dropped); after
:data:`PAUSE_AFTER` in a row the reader pauses a little between tries, so a dead device does not
spin a core.

Stats: ``frames`` every frame received, ``bad_frames`` the error frames; ``errors`` reception errors.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from av4ev_cli.links.can_bus import close_bus, open_bus
from av4ev_cli.links.wire import Wire

RECV_TIMEOUT_S = 0.05  # how often the reader looks at the stop flag
PAUSE_AFTER = 10  # reception errors in a row before the reader pauses between tries
ERROR_PAUSE_S = 0.02


class CanLink(Wire[Any]):
    """One python-can bus: its frames (``can.Message``) to the listeners."""

    name = "can"

    def __init__(self, interface: str, channel: str | None, bitrate: int = 50000, sample_point_pct: float | None = None,
                 receive_own_messages: bool = False, clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(clock)
        self.interface, self.channel, self.bitrate = interface, channel, bitrate
        self.bus = open_bus(interface, channel, bitrate, sample_point_pct, receive_own_messages)

    def send(self, msg: Any) -> None:
        """Send one frame (python-can's CanError when it cannot)."""
        self.bus.send(msg)
        self._count("sent")

    def _run(self) -> None:
        errors_in_row = 0
        while not self.stopping:
            try:
                msg = self.bus.recv(RECV_TIMEOUT_S)
            except Exception as exc:  # python-can's CanOperationError and the like: counted, tried again
                self._failed(exc)
                errors_in_row += 1
                if errors_in_row > PAUSE_AFTER:
                    self.wait(ERROR_PAUSE_S)
                continue
            if msg is None:
                continue
            errors_in_row = 0
            if msg.is_error_frame:
                self._bad()
            self._publish(self.clock(), msg)

    def _release(self) -> None:
        close_bus(self.bus)
