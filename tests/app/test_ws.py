"""``/ws/telemetry``: frames with the issue's fields; slow or dead clients never hold others up."""

from __future__ import annotations

import asyncio
import json
import threading

from fastapi.testclient import TestClient

from sloshless.app.schemas import TelemetryFrame
from sloshless.app.telemetry import EncodedFrame
from sloshless.app.ws import ClientSlot, TelemetryHub
from tests.app.schemas.test_schemas import _frame

FIELDS = {"t", "base", "arm", "tray", "cup", "water", "controller", "goal", "estop"}


def test_frames_carry_the_required_fields(client: TestClient) -> None:
    with client.websocket_connect("/ws/telemetry") as ws:
        frames = [json.loads(ws.receive_text()) for _ in range(10)]
    for f in frames:
        assert FIELDS <= set(f)
        TelemetryFrame.model_validate(f)
        assert set(f["tray"]) >= {"position", "quaternion", "tilt_deg", "speed_mps", "acc_mps2"}
        assert set(f["water"]) >= {"slosh_deg", "wall_rise_m", "spill_margin", "spilled"}
        assert set(f["controller"]) >= {"name", "status", "solve_ms"}
    seqs = [f["seq"] for f in frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    # 50 Hz from a 100 Hz loop: frames are skipped, never repeated.
    assert all(b - a >= 1 for a, b in zip(seqs, seqs[1:], strict=False))


def test_latest_only_mailbox() -> None:
    async def run() -> ClientSlot:
        slot = ClientSlot()
        for text in ("a", "b", "c"):
            slot.offer(text)
        assert slot.ready.is_set() and slot.take() == "c"
        assert not slot.ready.is_set() and slot.take() is None
        return slot

    assert asyncio.run(run()).skipped == 2


class _Runtime:
    """Publishes a new frame every 10 ms from a thread of its own, as the control loop does."""

    def __init__(self) -> None:
        self.packet: EncodedFrame | None = None
        self.listeners: list = []
        self.encoded = 0

    def latest_packet(self) -> EncodedFrame | None:
        return self.packet

    def subscribe_telemetry(self, listener):
        self.listeners.append(listener)
        stop = threading.Event()

        def publish() -> None:
            seq = 0
            while not stop.wait(0.01):
                seq += 1
                self.packet = EncodedFrame(_frame().model_copy(update={"seq": seq}))
                listener(self.packet)

        threading.Thread(target=publish, daemon=True).start()
        return stop.set


class _Socket:
    """A WebSocket double: ``stuck`` ones never finish a send (a dead or slow peer)."""

    def __init__(self, stuck: bool) -> None:
        self.stuck = stuck
        self.sent: list[str] = []
        self.closed = False

    async def accept(self, subprotocol=None) -> None:
        pass

    async def send_text(self, text: str) -> None:
        if self.stuck:
            await asyncio.Event().wait()
        self.sent.append(text)

    async def receive(self) -> dict:
        await asyncio.Event().wait()
        return {}

    async def close(self) -> None:
        self.closed = True


def test_a_stuck_client_is_dropped_and_others_keep_receiving() -> None:
    async def run() -> tuple[TelemetryHub, _Socket, _Socket]:
        hub = TelemetryHub(_Runtime(), hz=100.0, send_timeout_s=0.2)
        hub.start()
        stuck, fast = _Socket(True), _Socket(False)
        t_stuck = asyncio.ensure_future(hub.serve(stuck, None))
        t_fast = asyncio.ensure_future(hub.serve(fast, None))
        await asyncio.wait_for(t_stuck, 5.0)  # dropped after its send blocked 0.2 s
        n = len(fast.sent)
        while len(fast.sent) < n + 10:  # the other client still gets new frames
            await asyncio.sleep(0.01)
        t_fast.cancel()
        await hub.stop()
        return hub, stuck, fast

    hub, stuck, fast = asyncio.run(run())
    assert hub.dropped == 1 and stuck.closed and not stuck.sent
    seqs = [json.loads(t)["seq"] for t in fast.sent]
    assert seqs == sorted(seqs)


def test_websocket_client_leaving_is_forgotten(client: TestClient) -> None:
    hub = client.app.state.telemetry_hub
    with client.websocket_connect("/ws/telemetry") as ws:
        ws.receive_text()
        assert len(hub.clients) == 1
    import time

    deadline = time.monotonic() + 5
    while hub.clients and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not hub.clients
