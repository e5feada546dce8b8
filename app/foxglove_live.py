"""``sloshless serve --foxglove-port PORT``: Foxglove's own live WebSocket server (its SDK's),
so a Foxglove user connects to the running robot (*Open connection*, *Foxglove WebSocket*,
``ws://127.0.0.1:PORT``) and sees what a recording shows.

It runs in the API process (beside uvicorn; the control loop has a process of its own) and
publishes, from the telemetry frames the API process receives, the recording's topics
(:mod:`sims.foxglove_scene`): ``/tf``, ``/scene/payload``, ``/scene/obstacles``, ``/scene/goal``,
``/controller/predicted_path``, ``/robot_description`` (sent again to each client that
subscribes), and ``/telemetry`` (the frame's JSON, for plots). The frame listener only keeps the
latest frame and wakes a publishing thread of its own, which converts (FK, entities: about 0.3
ms of CPU a frame) and hands the messages to the SDK (its server sends from its own threads),
only while a client subscribes to something: nothing here can stall the loop, and a slow client
loses frames (the SDK's per-client backlog), never the service.

Access: the SDK's server has no hook to check a token, so it listens on loopback only
(``127.0.0.1``), whatever ``settings.host`` is: the same rule as the API's (no token, loopback
only), with no way to hand out the token. It is read-only: no capability is advertised that lets
a client publish, call services or set parameters. From another machine, tunnel it (``ssh -L
PORT:127.0.0.1:PORT robot``).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from typing import Any

import foxglove
from foxglove.channels import FrameTransformsChannel, PosesInFrameChannel, SceneUpdateChannel
from foxglove.websocket import ChannelView, Client, ServerListener

from sloshless.app.schemas import TelemetryFrame
from sloshless.sims import foxglove_scene as fox
from sloshless.sims.recording import model_schema

log = logging.getLogger(__name__)

#: Where the server listens: loopback only (module docstring).
HOST = "127.0.0.1"
TELEMETRY = "/telemetry"


class _Listener(ServerListener):
    """Sends ``/robot_description`` again when a client subscribes to it."""

    def __init__(self, live: FoxgloveLive) -> None:
        self._live = live

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        if channel.topic == fox.ROBOT_DESCRIPTION:
            self._live.send_robot_description()


class FoxgloveLive:
    """The SDK's WebSocket server publishing ``runtime``'s telemetry as Foxglove topics.

    Args:
        runtime: the service's runtime (:class:`app.runtime.process.LoopProcess` or
            :class:`app.runtime.service.Runtime`: ``robot``, ``scene``, ``goals``,
            ``subscribe_telemetry``), started.
        port: the TCP port (0: any free one; :attr:`port` says which).

    Raises:
        ValueError: the port cannot be listened on (one line).
    """

    def __init__(self, runtime: Any, port: int) -> None:
        self.runtime = runtime
        self.scene = fox.FoxgloveScene(runtime.robot, lambda: runtime.scene.payload)
        self.context = foxglove.Context()
        ctx = self.context
        self._channels: dict[str, Any] = {
            fox.TF: FrameTransformsChannel(fox.TF, context=ctx),
            fox.SCENE_PAYLOAD: SceneUpdateChannel(fox.SCENE_PAYLOAD, context=ctx),
            fox.SCENE_OBSTACLES: SceneUpdateChannel(fox.SCENE_OBSTACLES, context=ctx),
            fox.SCENE_GOAL: SceneUpdateChannel(fox.SCENE_GOAL, context=ctx),
            fox.PREDICTED_PATH: PosesInFrameChannel(fox.PREDICTED_PATH, context=ctx),
            fox.ROBOT_DESCRIPTION: foxglove.Channel(
                fox.ROBOT_DESCRIPTION, schema=fox.ROBOT_DESCRIPTION_SCHEMA, context=ctx),
            TELEMETRY: foxglove.Channel(TELEMETRY, schema=model_schema(TelemetryFrame),
                                        context=ctx),
        }
        try:
            self.server = foxglove.start_server(
                name="sloshless", host=HOST, port=port, context=ctx, capabilities=[],
                server_listener=_Listener(self))
        except Exception as exc:  # the SDK's error: the port is taken, say
            raise ValueError(f"foxglove port {port}: cannot listen on {HOST}:{port} ({exc})") \
                from None
        self._latest: Any = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._goal: tuple[str, str] | None = None  # id, status last drawn
        self.published = 0
        self.errors = 0
        self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
        self._thread.start()
        self._unsubscribe = runtime.subscribe_telemetry(self._offer)

    @property
    def port(self) -> int:
        """The port it listens on."""
        return self.server.port

    def send_robot_description(self) -> None:
        self._channels[fox.ROBOT_DESCRIPTION].log(self.scene.robot_description())

    def stop(self) -> None:
        """Stop publishing and close the server. Idempotent."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._unsubscribe()
        self._wake.set()
        self._thread.join(2.0)
        self.server.stop()

    # ----------------------------------------------------------------- threads
    def _offer(self, packet: Any) -> None:  # the frame reader's (or the loop's) thread
        with self._lock:
            self._latest = packet
        self._wake.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                packet, self._latest = self._latest, None
            if packet is None or self._stop.is_set():
                continue
            try:
                self._publish(packet)
            except Exception:  # a bad frame: say so (once), keep serving the next ones
                self.errors += 1
                if self.errors == 1:
                    log.exception("foxglove live: publishing a frame (logged once)")

    def _publish(self, packet: Any) -> None:
        if not any(ch.has_sinks() for ch in self._channels.values()):
            return  # no client subscribed to anything: nothing to build
        data = packet.text  # the frame's JSON (both runtimes' packets have it)
        now = time.time_ns()
        frame = json.loads(data)
        messages = self.scene.from_frame(frame, now)
        messages += self._goal_messages(frame.get("goal"), now)
        plan = fox.plan_message(now, frame.get("predicted_tray_path"))
        if plan is not None:
            messages.append((fox.PREDICTED_PATH, plan))
        for topic, message in messages:
            self._channels[topic].log(message, log_time=now)
        self._channels[TELEMETRY].log(data.encode(), log_time=now)
        self.published += 1

    def _goal_messages(self, ref: dict | None, now: int) -> list[fox.Message]:
        """``/scene/goal`` when the frame's goal (id, status) changes."""
        key = (ref["id"], ref["status"]) if ref else None
        if key == self._goal:
            return []
        previous, self._goal = self._goal, key
        if key is None:  # no goal now: the last one ended
            return self.scene.goal(now, previous[0], "canceled", (0, 0, 0), 0.0)
        try:
            record = self.runtime.goals.get(key[0])
        except Exception:  # gone from the history meanwhile: nothing to draw
            return []
        g = record.goal
        return self.scene.goal(now, key[0], key[1], g.position, g.yaw)
