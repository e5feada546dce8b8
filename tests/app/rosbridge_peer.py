"""A small rosbridge v2 server for the tests: it records every op it receives and, once a client
subscribes, publishes ``sensor_msgs/JointState`` and ``nav_msgs/Odometry`` at 100 Hz.

It can also act as the robot and as a faulty one:

- ``integrate``: the published state follows the commands it receives (the base as a unicycle,
  the arm joints at the commanded rates, kinova's deg/s converted), so goals can be reached;
- ``corrupt``: a function applied to every joint state before it is sent (NaN, missing joints,
  garbage);
- ``stamp_offset_s``: added to the header stamps (the robot's clock jumps);
- ``reject``: topic -> reason; each publish on it is answered with a rosbridge ``status`` error,
  as a strict server answers a message it cannot convert;
- ``go_down()`` / ``come_back()``: the server closes every connection and stops listening, then
  listens again on the same port.

And as a motion-capture system (vrpn_client_ros): ``poses`` maps a topic to a function of the
peer's clock (s, Unix time) giving the message to publish on it every period once a client
subscribes (:func:`pose_stamped`; None: nothing this period).
"""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve

from sloshless.controller import kinova_j2n6s300 as kin

#: Published joint order: shuffled, with the three fingers, as a driver may send them.
JOINT_ORDER = ["j2n6s300_joint_finger_1", *reversed(kin.ARM_JOINTS), "j2n6s300_joint_finger_2",
               "j2n6s300_joint_finger_3"]
PERIOD_S = 0.01


class RosbridgePeer:
    """Runs in its own thread; ``received`` holds the decoded ops in arrival order."""

    def __init__(self, joint_state_topic: str = "/j2n6s300_driver/out/joint_state",
                 odom_topic: str = "/odometry/filtered", cmd_vel_topic: str = "/cmd_vel",
                 joint_velocity_topic: str = "/j2n6s300_driver/in/joint_velocity",
                 joint_names: list[str] | None = None) -> None:
        self.joint_state_topic = joint_state_topic
        self.odom_topic = odom_topic
        self.cmd_vel_topic = cmd_vel_topic
        self.joint_velocity_topic = joint_velocity_topic
        self.received: list[dict[str, Any]] = []
        #: when each of ``received`` arrived (time.monotonic, s)
        self.received_t: list[float] = []
        self.publishing = True
        self.integrate = False
        self.corrupt: Callable[[dict[str, Any]], Any] | None = None
        self.stamp_offset_s = 0.0
        self.reject: dict[str, str] = {}
        self.poses: dict[str, Callable[[float], Any]] = {}
        self.connections = 0
        #: the arm's joints it publishes (default the Jaco2's, shuffled among its fingers)
        self.joint_names = joint_names
        n = len(joint_names) if joint_names else len(kin.ARM_JOINTS)
        self.q = [0.1 * (i + 1) for i in range(n)]  # arm joint i+1 -> 0.1 (i+1) rad
        self.dq = [0.01 * (i + 1) for i in range(n)]
        self.pose = (1.5, -0.5, 0.7)  # x, y, yaw
        self.twist = (0.25, -0.1)
        self.twist_y = 0.0  # sideways speed in the odometry, m/s (an omni base's)
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._server: Server | None = None
        self._clients: set[ServerConnection] = set()
        self.port = 0

    def start(self) -> RosbridgePeer:
        self._thread.start()
        self._ready.wait(5.0)
        return self

    def stop(self) -> None:
        self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(5.0)

    def go_down(self) -> None:
        """Close every connection and stop listening (the robot's server is gone)."""
        asyncio.run_coroutine_threadsafe(self._close_server(), self._loop).result(5.0)

    def come_back(self) -> None:
        """Listen again on the same port."""
        asyncio.run_coroutine_threadsafe(self._open_server(self.port), self._loop).result(5.0)

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def ops(self, op: str, topic: str | None = None) -> list[dict[str, Any]]:
        with self._lock:
            return [m for m in self.received if m.get("op") == op
                    and (topic is None or m.get("topic") == topic)]

    def arrivals(self, op: str, topic: str | None = None) -> list[float]:
        """When each op ``op`` (on ``topic``) arrived (time.monotonic, s)."""
        with self._lock:
            return [t for m, t in zip(self.received, self.received_t, strict=True)
                    if m.get("op") == op and (topic is None or m.get("topic") == topic)]

    # ----------------------------------------------------------------- server
    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._main())

    async def _main(self) -> None:
        self._stop = asyncio.Event()
        await self._open_server(0)
        self.port = self._server.sockets[0].getsockname()[1]
        self._ready.set()
        integrator = asyncio.ensure_future(self._integrate())
        await self._stop.wait()
        integrator.cancel()
        await self._close_server()

    async def _open_server(self, port: int) -> None:
        self._server = await serve(self._handle, "127.0.0.1", port)

    async def _close_server(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def _handle(self, ws: ServerConnection) -> None:
        subscribed: set[str] = set()
        self.connections += 1
        pub = asyncio.ensure_future(self._publish(ws, subscribed))
        try:
            async for raw in ws:
                msg = json.loads(raw)
                with self._lock:
                    self.received.append(msg)
                    self.received_t.append(time.monotonic())
                op, topic = msg.get("op"), msg.get("topic")
                if op == "subscribe":
                    subscribed.add(topic)
                elif op == "unsubscribe":
                    subscribed.discard(topic)
                elif op == "publish":
                    self._command(topic, msg.get("msg") or {})
                    if topic in self.reject:
                        await ws.send(json.dumps({"op": "status", "level": "error",
                                                  "msg": self.reject[topic]}))
        except Exception:
            pass
        finally:
            pub.cancel()

    def _command(self, topic: str, msg: dict[str, Any]) -> None:
        if topic == self.cmd_vel_topic:
            self._cmd_twist = (msg["linear"]["x"], msg["angular"]["z"])
            self._cmd_vy = msg["linear"]["y"]
        elif topic == self.joint_velocity_topic and "data" in msg:  # Float64MultiArray, rad/s
            self._cmd_dq = [float(v) for v in msg["data"]]
        elif topic == self.joint_velocity_topic:
            self._cmd_dq = [math.radians(msg[f"joint{i}"]) for i in range(1, len(self.q) + 1)]

    async def _integrate(self) -> None:
        self._cmd_twist, self._cmd_dq, self._cmd_vy = (0.0, 0.0), [0.0] * len(self.q), 0.0
        while True:
            await asyncio.sleep(PERIOD_S)
            if not self.integrate:
                continue
            (v, w), vy = self._cmd_twist, self._cmd_vy
            x, y, yaw = self.pose
            c, s = math.cos(yaw), math.sin(yaw)
            self.pose = (x + (v * c - vy * s) * PERIOD_S, y + (v * s + vy * c) * PERIOD_S,
                         yaw + w * PERIOD_S)
            self.twist, self.twist_y = (v, w), vy
            self.dq = list(self._cmd_dq)
            self.q = [q + dq * PERIOD_S for q, dq in zip(self.q, self.dq, strict=True)]

    async def _publish(self, ws: ServerConnection, subscribed: set[str]) -> None:
        while True:
            await asyncio.sleep(PERIOD_S)
            if not self.publishing:
                continue
            if self.joint_state_topic in subscribed:
                msg = self._joint_state()
                if self.corrupt is not None:
                    msg = self.corrupt(msg)
                await ws.send(json.dumps({"op": "publish", "topic": self.joint_state_topic,
                                          "msg": msg}))
            if self.odom_topic in subscribed:
                await ws.send(json.dumps({"op": "publish", "topic": self.odom_topic,
                                          "msg": self._odometry()}))
            now = time.time()
            for topic, make in list(self.poses.items()):
                msg = make(now) if topic in subscribed else None
                if msg is not None:
                    await ws.send(json.dumps({"op": "publish", "topic": topic, "msg": msg}))

    def _stamp(self) -> dict[str, int]:
        now = time.time() + self.stamp_offset_s
        return {"secs": int(now), "nsecs": int((now % 1.0) * 1e9)}

    def _joint_state(self) -> dict[str, Any]:
        names = self.joint_names or kin.ARM_JOINTS
        order = self.joint_names or JOINT_ORDER
        by_name = dict(zip(names, zip(self.q, self.dq, strict=True), strict=True))
        pos = [by_name.get(n, (0.5, 0.0))[0] for n in order]
        vel = [by_name.get(n, (0.0, 0.0))[1] for n in order]
        return {"header": {"seq": 0, "stamp": self._stamp(), "frame_id": ""},
                "name": list(order), "position": pos, "velocity": vel, "effort": [0.0] * len(pos)}

    def _odometry(self) -> dict[str, Any]:
        x, y, yaw = self.pose
        return {"header": {"stamp": self._stamp(), "frame_id": "odom"},
                "child_frame_id": "base_link",
                "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                                  "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2),
                                                  "w": math.cos(yaw / 2)}},
                         "covariance": [0.0] * 36},
                "twist": {"twist": {"linear": {"x": self.twist[0], "y": self.twist_y, "z": 0.0},
                                    "angular": {"x": 0.0, "y": 0.0, "z": self.twist[1]}},
                          "covariance": [0.0] * 36}}


def pose_stamped(t: float, position: tuple[float, float, float], frame_id: str = "world"
                 ) -> dict[str, Any]:
    """A ``geometry_msgs/PoseStamped`` (ROS 1 stamp) at ``position`` (m), stamped ``t`` (s)."""
    x, y, z = position
    secs, nsecs = divmod(round(t * 1e9), 1_000_000_000)
    return {"header": {"seq": 0, "stamp": {"secs": secs, "nsecs": nsecs}, "frame_id": frame_id},
            "pose": {"position": {"x": x, "y": y, "z": z},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
