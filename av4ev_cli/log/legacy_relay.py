"""A relay for viewers that still ask for ``foxglove.websocket.v1`` (``drive --foxglove-legacy``).

The Foxglove SDK's live server accepts only the WebSocket subprotocol ``foxglove.sdk.v1``; Foxglove Studio's
open-source releases and Lichtblick before its December 2025 releases ask for ``foxglove.websocket.v1`` and get
HTTP 400. The protocol is the same under both names, so the relay accepts either name, opens one connection of
its own to the SDK server per viewer (``foxglove.sdk.v1``) and passes every frame both ways unchanged.

It runs an asyncio loop in a daemon thread beside the drive's loop; a viewer that goes away, or an SDK server
that does, closes only that viewer's pair of connections.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from typing import Any

from av4ev_cli.errors import WorkFailed

SDK_SUBPROTOCOL = "foxglove.sdk.v1"
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"
START_TIMEOUT_S = 5.0

_quiet = logging.getLogger("av4ev.legacy_relay")  # websockets' own reports would break the live table
_quiet.addHandler(logging.NullHandler())
_quiet.propagate = False


async def _pipe(source: Any, sink: Any) -> None:
    async for frame in source:
        await sink.send(frame)


class LegacyRelay:
    """Viewers on ``host:port`` (either subprotocol), relayed to the SDK server at ``upstream_url``."""

    def __init__(self, host: str, port: int, upstream_url: str) -> None:
        self.host, self.port, self.upstream_url = host, port, upstream_url
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="foxglove-legacy-relay", daemon=True)
        self._server: Any = None

    def start(self) -> int:
        """Listen; returns the port bound. WorkFailed (one line) if the address cannot be bound."""
        self._thread.start()
        try:
            self._server = asyncio.run_coroutine_threadsafe(self._serve(), self._loop).result(START_TIMEOUT_S)
        except OSError as exc:
            self.stop()
            raise WorkFailed(f"could not start the Foxglove relay on {self.host}:{self.port}: "
                             f"{exc.strerror or exc}") from None
        self.port = int(self._server.sockets[0].getsockname()[1])
        return self.port

    async def _serve(self) -> Any:
        from websockets.asyncio.server import serve
        from websockets.typing import Subprotocol

        return await serve(self._relay, self.host, self.port, compression=None, max_size=None, logger=_quiet,
                           subprotocols=[Subprotocol(LEGACY_SUBPROTOCOL), Subprotocol(SDK_SUBPROTOCOL)])

    async def _relay(self, viewer: Any) -> None:
        """One viewer: its own connection to the SDK server, frames copied both ways until either side closes."""
        from websockets.asyncio.client import connect
        from websockets.exceptions import WebSocketException
        from websockets.typing import Subprotocol

        try:
            async with connect(self.upstream_url, subprotocols=[Subprotocol(SDK_SUBPROTOCOL)], compression=None,
                               max_size=None, logger=_quiet) as sdk:
                both = [asyncio.create_task(_pipe(viewer, sdk)), asyncio.create_task(_pipe(sdk, viewer))]
                done, pending = await asyncio.wait(both, return_when=asyncio.FIRST_COMPLETED)
                for task in pending:
                    task.cancel()
                for task in done:
                    task.exception()  # a closed connection ends the pipe: retrieved, so asyncio does not print it
        except (OSError, WebSocketException):
            pass  # the SDK server or the viewer went away: this viewer's connection ends
        await viewer.close()

    def stop(self) -> None:
        """Close every relayed connection and the loop's thread (idempotent)."""
        if self._server is not None:
            server, self._server = self._server, None
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(self._close(server), self._loop).result(START_TIMEOUT_S)
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(START_TIMEOUT_S)
        if not self._thread.is_alive() and not self._loop.is_closed():
            self._loop.close()

    @staticmethod
    async def _close(server: Any) -> None:
        server.close()
        await server.wait_closed()
