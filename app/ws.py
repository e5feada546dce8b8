"""``/ws/telemetry``: JSON telemetry frames at ``telemetry_hz`` (50 Hz) to every client.

The control loop publishes a frame at the telemetry rate (:meth:`Runtime.subscribe_telemetry`)
and wakes the broadcaster task, which hands the frame's JSON text, encoded once for every client
and the recording (:class:`app.telemetry.EncodedFrame`), to each client's latest-only mailbox (a
client that falls behind skips frames, it never receives stale ones). Each client has one sender
task: per frame one wake-up and one send (no task, timer or wait set is made per frame). A client
whose send has been blocked longer than ``ws_send_timeout_s`` is dropped by the broadcaster.
Nothing here can slow the control loop (which only swaps a reference and wakes the event loop)
or the other clients. Frames are not compressed per client (``sloshless serve`` turns
permessage-deflate off): compressing would encode every frame again, once per client.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from dataclasses import dataclass, field

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from sloshless.app.api.deps import token_matches, websocket_token
from sloshless.app.runtime import Runtime

log = logging.getLogger(__name__)

router = APIRouter()


@dataclass(eq=False)
class ClientSlot:
    """A client's latest-only mailbox: the newest frame's text; a frame not yet taken when the
    next one comes is replaced (and counted as skipped).

    Attributes:
        ready: set while a frame waits.
        latest: the waiting frame's text.
        sent: frames sent to this client.
        skipped: frames it missed because it was still sending an earlier one.
        sending_since: event-loop time its current send started (None: not sending), s.
        sender: its sender task.
    """

    ready: asyncio.Event = field(default_factory=asyncio.Event)
    latest: str | None = None
    sent: int = 0
    skipped: int = 0
    sending_since: float | None = None
    sender: asyncio.Task | None = None

    def offer(self, text: str) -> None:
        if self.latest is not None:
            self.skipped += 1
        self.latest = text
        self.ready.set()

    def take(self) -> str | None:
        text, self.latest = self.latest, None
        self.ready.clear()
        return text


class TelemetryHub:
    """Fans the latest frame out to the WebSocket clients.

    Args:
        runtime: where frames come from.
        hz: frames per second sent to each client.
        send_timeout_s: a client whose send blocks this long is dropped.
    """

    def __init__(self, runtime: Runtime, hz: float, send_timeout_s: float) -> None:
        self.runtime = runtime
        self.period_s = 1.0 / hz
        self.send_timeout_s = send_timeout_s
        self.clients: set[ClientSlot] = set()
        self.dropped = 0
        self.broadcasts = 0
        self._task: asyncio.Task | None = None
        self._wake: asyncio.Event | None = None
        self._unsubscribe = None

    def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        wake = self._wake

        def published(_packet) -> None:  # on the control loop's thread
            if self.clients:
                loop.call_soon_threadsafe(wake.set)

        self._unsubscribe = self.runtime.subscribe_telemetry(published)
        self._task = loop.create_task(self._broadcast())

    async def stop(self) -> None:
        if self._unsubscribe is not None:
            self._unsubscribe()
            self._unsubscribe = None
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    async def _broadcast(self) -> None:
        last_seq = -1
        while True:
            await self._wake.wait()
            self._wake.clear()
            packet = self.runtime.latest_packet()
            if packet is None or packet.seq == last_seq or not self.clients:
                continue
            last_seq = packet.seq
            text = packet.text  # encoded once, for every client and the recording
            self.broadcasts += 1
            now = asyncio.get_running_loop().time()
            for slot in list(self.clients):
                since = slot.sending_since
                if since is not None and now - since > self.send_timeout_s:
                    self._drop(slot)
                    continue
                slot.offer(text)

    def _drop(self, slot: ClientSlot) -> None:
        """Drop a client whose send has blocked longer than ``send_timeout_s``."""
        self.clients.discard(slot)
        self.dropped += 1
        log.info("dropping a telemetry client: send blocked for more than %.1f s",
                 self.send_timeout_s)
        if slot.sender is not None:
            slot.sender.cancel()

    async def serve(self, websocket: WebSocket, subprotocol: str | None) -> None:
        """Run one client until it leaves or is dropped."""
        await websocket.accept(subprotocol=subprotocol)
        slot = ClientSlot()
        slot.sender = asyncio.ensure_future(self._send_frames(websocket, slot))
        receiver = asyncio.ensure_future(self._drain(websocket))
        receiver.add_done_callback(lambda _: slot.sender.cancel())  # the client left
        self.clients.add(slot)
        try:
            await asyncio.wait({slot.sender})
        finally:
            self.clients.discard(slot)
            slot.sender.cancel()
            receiver.cancel()
            with contextlib.suppress(Exception):
                await websocket.close()

    @staticmethod
    async def _send_frames(websocket: WebSocket, slot: ClientSlot) -> None:
        """Send each frame offered to ``slot`` (per frame: one wake-up, one send)."""
        loop = asyncio.get_running_loop()
        with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
            while True:
                await slot.ready.wait()
                text = slot.take()
                if text is None:
                    continue
                slot.sending_since = loop.time()
                await websocket.send_text(text)
                slot.sending_since = None
                slot.sent += 1

    @staticmethod
    async def _drain(websocket: WebSocket) -> None:
        """Read (and ignore) what the client sends, to notice when it goes away."""
        with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
            while True:
                message = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    return


@router.websocket("/ws/telemetry")
async def telemetry(websocket: WebSocket) -> None:
    """Telemetry frames (:class:`app.schemas.TelemetryFrame` JSON). When the service has a
    token, pass it as ``?token=...`` or as the subprotocols ``["bearer", token]``."""
    app = websocket.app
    token, subprotocol = websocket_token(websocket)
    if not token_matches(app.state.settings, token):
        await websocket.close(code=1008, reason="missing or wrong token")
        return
    hub: TelemetryHub | None = getattr(app.state, "telemetry_hub", None)
    if hub is None:
        await websocket.close(code=1013, reason="service not running")
        return
    await hub.serve(websocket, subprotocol)
