"""The real robot over rosbridge v2 (JSON over WebSocket, the ``websockets`` package).

Publishes the base's ``geometry_msgs/Twist`` and the arm's joint velocities on every control tick
(100 Hz): ``kinova_msgs/JointVelocity`` (deg/s, kinova-ros: the Jaco2) or
``std_msgs/Float64MultiArray`` (rad/s, ros2_control's ``forward_velocity_controller``: Gen3, UR);
subscribes to the arm's ``sensor_msgs/JointState`` (the robot's joints by name) and the base's
``nav_msgs/Odometry``. Topics and the arm command's type come from the robot file's ``bridge:``
section (:class:`BridgeTopics`), each overridden by its ``rosbridge.*`` setting where given. The
connection runs on its own thread and event loop, so the control loop never waits on the network.
Commands are velocities: where the event loop finds several waiting (it ran late),
it sends only the newest of each (base, arm; ``coalesced`` counts the others), never a burst of
stale ones.

The bridge *holds* the robot (it is not ok, and commands from the loop are not sent) while any of
these stands; the one sender of zero velocities then is the watchdog task, at 100 Hz:

- **watchdog**: a state topic has been silent for ``watchdog_s`` (0.1 s), or the control loop
  has not sent a command for that long;
- **start-up grace**: after each (re)connection, until the first message of every state topic
  has arrived (at most ``connect_timeout_s``; then the watchdog trips on the missing topic);
- **bad state**: a joint state or odometry that cannot be read (NaN, a missing arm joint, a wrong
  type) is dropped and held as a fault for ``FAULT_HOLD_S`` after the last one;
- **server error**: a rosbridge ``status`` message at level ``error`` (the server refusing one of
  our operations, e.g. a command whose message it cannot convert) is a fault the same way;
  ``warning`` statuses are reported without holding.

A lost connection is retried with exponential backoff (``RECONNECT_MIN_S`` doubling to
``RECONNECT_MAX_S``), re-advertising and re-subscribing; until it is back, :meth:`status` says
``connected: false`` with the reason and the next attempt. Robot time stamps in the messages are
not used: state is timed by this machine's monotonic clock when it arrives, so a jump of the
robot's clock changes nothing. ``unsubscribe`` / ``unadvertise`` carry the ids the topics were
subscribed and advertised with (rosbridge matches them by id).

Obstacles tracked by motion capture (``mocap.obstacles``): the bridge subscribes to each one's
``geometry_msgs/PoseStamped`` (vrpn_client_ros, ``/vrpn_client_node/<name>/pose``) and
:mod:`app.bridges.mocap` estimates its velocity from the poses' *stamps*; each reading carries
the tracked obstacles (:attr:`BridgeReading.obstacles`) and :meth:`tracks` their health. A bad
or stale pose never holds the robot: the obstacle is kept (stale: grown) and health says why.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, WebSocketException

from sloshless.app.bridges import rosbridge_msgs as msgs
from sloshless.app.bridges.base import BridgeReading, BridgeStatus, RobotBridge
from sloshless.app.bridges.mocap import MocapTracks
from sloshless.app.errors import BridgeError
from sloshless.app.schemas import TrackHealth
from sloshless.app.settings import RosbridgeSettings
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.robot_description import RobotDescription, default_robot_description

log = logging.getLogger(__name__)

WATCHDOG_PERIOD_S = 0.01
RECONNECT_MIN_S = 0.25
RECONNECT_MAX_S = 5.0
FAULT_HOLD_S = 1.0
SEND_QUEUE = 64



@dataclass(frozen=True)
class BridgeTopics:
    """The topics of one robot: ``cmd_vel`` (Twist), ``arm_command`` of ``arm_command_type``,
    ``joint_state`` and ``odom`` (``cmd_vel`` and ``odom`` ``None`` for a fixed base: it stands
    at the world's origin, the frame its arm's goals are given in)."""

    cmd_vel: str | None
    arm_command: str
    arm_command_type: str
    joint_state: str
    odom: str | None

    @property
    def state(self) -> tuple[str, ...]:
        """The topics the robot's state comes from."""
        return (self.joint_state,) if self.odom is None else (self.joint_state, self.odom)


def resolve_topics(settings: RosbridgeSettings, robot: RobotDescription) -> BridgeTopics:
    """The robot file's ``bridge:`` topics, each overridden by its setting where given.

    A fixed base has no ``cmd_vel`` or ``odom`` (a setting naming one is ignored).

    Raises:
        BridgeError: a topic neither the file nor the settings give (one line naming it).
    """
    spec = robot.spec.bridge
    given = {"arm_command": (settings.joint_velocity_topic, spec and spec.arm_command),
             "joint_state": (settings.joint_state_topic, spec and spec.joint_state)}
    out: dict[str, str | None] = {"cmd_vel": None, "odom": None}
    if robot.base_motion.moves:
        given.update({"cmd_vel": (settings.cmd_vel_topic, spec and spec.base_command),
                      "odom": (settings.odom_topic, spec and spec.odometry)})
    for key, (setting, topic) in given.items():
        value = setting or (topic.topic if topic else None)
        if not value:
            raise BridgeError(f"rosbridge: no {key} topic: robot {robot.name}'s file has no "
                              f"bridge section for it and no rosbridge setting gives one")
        out[key] = value
    kind = settings.arm_command_type or (spec.arm_command.type if spec else msgs.JOINT_VELOCITY)
    return BridgeTopics(arm_command_type=kind, **out)


class RosbridgeBridge(RobotBridge):
    """A robot (default: a Jackal + j2n6s300) driven through a rosbridge_server: its base by
    ``cmd_vel`` (``linear.y`` too on an omni base; none for a fixed one), its arm by the robot
    file's arm command.

    Attributes:
        trips: how often the watchdog has tripped.
        reconnects: connections re-established after a loss.
        zero_batches: zero-velocity commands (twist + joint rates) the watchdog has queued while
            holding the robot.
    """

    name = "rosbridge"
    simulated = False

    def __init__(self, settings: RosbridgeSettings,
                 clock: Callable[[], float] = time.monotonic,
                 robot: RobotModel | None = None) -> None:
        self._cfg = settings
        description = robot.description if robot is not None else default_robot_description()
        self._topics = resolve_topics(settings, description)
        self._base = description.base_motion
        self._joint_names = description.joint_names
        self._n_arm = description.n_arm
        self._clock = clock
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ws: ClientConnection | None = None
        #: ((command, topic), message) pairs for the writer ("base" or "arm"); it sends the
        #: newest of each command and topic it finds waiting
        self._outbox: asyncio.Queue[tuple[tuple[str, str], str]] | None = None
        #: commands never sent because a newer one for their topic was waiting with them
        self.coalesced = 0
        self._tasks: list[asyncio.Task] = []
        self._closing = False
        self._t0 = clock()
        self._mocap = MocapTracks(settings.mocap)
        self._joint: tuple[list[float], list[float], float] | None = None
        #: ``((x, y, yaw, v, vy, omega), arrival time)``; a fixed base's stands at the origin
        self._odom: tuple[tuple[float, ...], float] | None = (
            None if self._topics.odom is not None else ((0.0,) * 6, clock()))
        self._last_send_t: float | None = None
        self._registered: dict[tuple[str, str], str] = {}  # (op, topic) -> the id it was sent with
        self._connected_t: float | None = None  # when the current connection opened
        self._fresh: set[str] = set()  # state topics heard from since then
        self._trip = ""
        self._fault = ""  # bad state or a server error, held FAULT_HOLD_S after the last one
        self._fault_t = -float("inf")
        self._warning = ""
        self._link = ""  # why it is not connected, and the next attempt
        self.trips = 0
        self.reconnects = 0
        self.zero_batches = 0

    # ----------------------------------------------------------------- lifecycle
    def connect(self) -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="rosbridge",
                                        daemon=True)
        self._thread.start()
        fut = asyncio.run_coroutine_threadsafe(self._start(), self._loop)
        try:
            fut.result(timeout=self._cfg.connect_timeout_s + 1.0)
        except Exception as exc:
            self.close()
            raise BridgeError(f"rosbridge at {self._cfg.url}: {exc}") from None

    async def _start(self) -> None:
        self._outbox = asyncio.Queue(maxsize=SEND_QUEUE)
        await asyncio.wait_for(self._open(), self._cfg.connect_timeout_s)
        self._tasks = [asyncio.ensure_future(c) for c in
                       (self._writer(), self._reader(), self._watchdog())]
        deadline = self._clock() + self._cfg.connect_timeout_s
        while self._joint is None or self._odom is None:
            if self._clock() > deadline:
                missing = [t for t, v in ((self._topics.joint_state, self._joint),
                                          (self._topics.odom, self._odom))
                           if v is None and t is not None]
                raise TimeoutError(f"no message on {', '.join(missing)} within "
                                   f"{self._cfg.connect_timeout_s:g} s")
            await asyncio.sleep(0.01)

    async def _open(self) -> None:
        c, t = self._cfg, self._topics
        ws = await connect(c.url, open_timeout=c.connect_timeout_s, max_queue=64)
        registered = {("advertise", t.cmd_vel): self._id("advertise"),
                      ("advertise", t.arm_command): self._id("advertise"),
                      ("subscribe", t.joint_state): self._id("subscribe"),
                      ("subscribe", t.odom): self._id("subscribe")}
        registered = {k: v for k, v in registered.items() if k[1] is not None}  # (a fixed base)
        types = {t.cmd_vel: msgs.TWIST, t.arm_command: t.arm_command_type,
                 t.joint_state: msgs.JOINT_STATE, t.odom: msgs.ODOMETRY}
        for topic in self._mocap.topics:
            registered[("subscribe", topic)] = self._id("subscribe")
            types[topic] = msgs.POSE_STAMPED
        with self._lock:
            self._connected_t = self._clock()
            self._fresh = set()
            self._trip = ""
        for (op, topic), op_id in registered.items():
            make = msgs.advertise if op == "advertise" else msgs.subscribe
            await ws.send(json.dumps(make(topic, types[topic], op_id)))
        self._registered = registered
        self._link = ""
        self._ws = ws

    def close(self) -> None:
        if self._loop is None or self._closing:
            return
        self._closing = True
        if self._loop.is_running():
            fut = asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop)
            with contextlib.suppress(Exception):
                fut.result(timeout=2.0)
            self._loop.call_soon_threadsafe(self._loop.stop)
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._loop.close()

    async def _shutdown(self) -> None:
        for task in self._tasks:
            task.cancel()
        ws = self._ws
        if ws is None:
            return
        with contextlib.suppress(Exception):
            for _topic, text in self._zero_messages():
                await ws.send(text)
            for (op, topic), op_id in self._registered.items():
                undo = msgs.unsubscribe if op == "subscribe" else msgs.unadvertise
                await ws.send(json.dumps(undo(topic, op_id)))
            await ws.close()

    # ----------------------------------------------------------------- control-loop side
    def read(self) -> BridgeReading:
        with self._lock:
            joint, odom = self._joint, self._odom
        if joint is None or odom is None:
            raise BridgeError("no robot state received yet")
        (x, y, yaw, v, vy, omega), _ = odom
        q, dq, _ = joint
        t = self._clock() - self._t0
        state = RobotState(t=t, base_pose=np.array([x, y, yaw]),
                           base_twist=np.array(self._base.of_command(v, vy, omega)),
                           q=np.array(q), dq=np.array(dq))
        return BridgeReading(state=state,
                             obstacles=self._mocap.obstacles(t) if self._mocap else None)

    def send(self, command: Command) -> None:
        """Publish ``command``; nothing while the robot is held (the watchdog sends the zeros)."""
        now = self._clock()
        with self._lock:
            self._last_send_t = now
            holding = bool(self._hold_reason(now))
        if holding:
            return
        if not command.is_finite():
            self.stop()
            return
        t = self._topics
        base = [] if t.cmd_vel is None else [(("base", t.cmd_vel), json.dumps(msgs.publish(
            t.cmd_vel, msgs.twist(command.v, command.omega, command.vy))))]
        self._post([*base, (("arm", t.arm_command), json.dumps(msgs.publish(
                        t.arm_command, msgs.arm_velocity(t.arm_command_type,
                                                         list(command.dq)))))])

    def stop(self) -> None:
        self._post(self._zero_messages())

    def status(self) -> BridgeStatus:
        if self._ws is None or self._closing:
            return BridgeStatus(False, False, self._link or f"not connected to {self._cfg.url}")
        with self._lock:
            reason, warning = self._hold_reason(self._clock()), self._warning
        return BridgeStatus(True, not reason, reason or warning)

    def tracks(self) -> list[TrackHealth]:
        """The motion-capture tracks' health now (:mod:`app.bridges.mocap`)."""
        return self._mocap.health(self._clock() - self._t0)

    def _hold_reason(self, now: float) -> str:
        """Why the robot is held now ('' if it is not). Call with the lock held."""
        if self._fault and now - self._fault_t < FAULT_HOLD_S:
            return self._fault
        if self._trip:
            return self._trip
        missing = self._missing_topics()
        if missing and self._connected_t is not None:
            return (f"starting: waiting for the first message on {', '.join(missing)} "
                    f"({now - self._connected_t:.2f} s since connecting)")
        return ""

    def _missing_topics(self) -> list[str]:
        return [topic for topic in self._topics.state if topic not in self._fresh]

    # ----------------------------------------------------------------- event-loop side
    def _id(self, op: str) -> str:
        return f"sloshless:{op}:{next(self._ids)}"

    def _zero_messages(self) -> list[tuple[tuple[str, str], str]]:
        t = self._topics
        base = [] if t.cmd_vel is None else [
            (("base", t.cmd_vel), json.dumps(msgs.publish(t.cmd_vel, msgs.twist(0.0, 0.0))))]
        return [*base, (("arm", t.arm_command), json.dumps(msgs.publish(
                    t.arm_command, msgs.arm_velocity(t.arm_command_type, [0.0] * self._n_arm))))]

    def _post(self, texts: list[tuple[tuple[str, str], str]]) -> None:
        loop, box = self._loop, self._outbox
        if loop is None or box is None or self._closing:
            return
        loop.call_soon_threadsafe(self._enqueue, texts)

    def _enqueue(self, texts: list[tuple[tuple[str, str], str]]) -> None:
        assert self._outbox is not None
        for text in texts:
            if self._outbox.full():  # keep the newest commands
                self._outbox.get_nowait()
            self._outbox.put_nowait(text)

    async def _writer(self) -> None:
        assert self._outbox is not None
        while True:
            batch = [await self._outbox.get()]
            while not self._outbox.empty():
                batch.append(self._outbox.get_nowait())
            # velocity commands: only the newest of each (base, arm) is worth sending, so a
            # backlog the event loop could not send in time goes out as one, never as a burst
            newest = dict(batch)
            self.coalesced += len(batch) - len(newest)
            ws = self._ws
            if ws is None:
                continue
            with contextlib.suppress(ConnectionClosed):
                for text in newest.values():
                    await ws.send(text)

    async def _reader(self) -> None:
        delay, attempt = RECONNECT_MIN_S, 0
        url = self._cfg.url
        while not self._closing:
            ws = self._ws
            try:
                if ws is None:
                    attempt += 1
                    await asyncio.wait_for(self._open(), self._cfg.connect_timeout_s)
                    self.reconnects += 1
                    log.info("rosbridge: reconnected to %s (attempt %d)", url, attempt)
                    delay, attempt = RECONNECT_MIN_S, 0
                    continue
                async for raw in ws:
                    self._on_message(raw)
                reason = "the server closed the connection"
            except (ConnectionClosed, WebSocketException, OSError, TimeoutError) as exc:
                reason = str(exc) or type(exc).__name__
            if self._closing:
                return
            if ws is not None:
                log.warning("rosbridge: lost the connection to %s: %s", url, reason)
            self._ws = None
            self._link = (f"not connected to {url}: {reason}; reconnecting in {delay:.2f} s "
                          f"(attempt {attempt + 1})")
            await asyncio.sleep(delay)
            delay = min(2.0 * delay, RECONNECT_MAX_S)

    def _on_message(self, raw: str | bytes) -> None:
        """Take one message from the server; nothing in it can stop the reader."""
        try:
            op = json.loads(raw)
        except ValueError:
            with self._lock:
                self._warning = "ignored a message that is not JSON"
            return
        if not isinstance(op, dict):
            return
        if op.get("op") == "status":
            self._on_status(op)
        elif op.get("op") == "publish":
            topic = op.get("topic")
            if topic in self._mocap:  # refusals are the track's, not the robot's
                self._mocap.on_message(topic, op.get("msg"), self._clock() - self._t0)
                return
            if topic not in self._topics.state:
                return
            now = self._clock()
            try:
                msg = op.get("msg")
                if not isinstance(msg, dict):
                    raise ValueError(f"the message is {type(msg).__name__}, not an object")
                if topic == self._topics.joint_state:
                    q, dq = msgs.parse_joint_state(msg, self._joint_names)
                    with self._lock:
                        self._joint = (q, dq, now)
                        self._fresh.add(topic)
                else:
                    odom = msgs.parse_odometry(msg)
                    with self._lock:
                        self._odom = (odom, now)
                        self._fresh.add(topic)
            except Exception as exc:  # NaN, missing joints, wrong types: hold the robot
                self._set_fault(f"bad state from the robot on {topic}: {exc}", now)

    def _on_status(self, op: dict) -> None:
        level, text = str(op.get("level", "")), str(op.get("msg", ""))
        about = f" (about {op['id']})" if op.get("id") else ""
        if level == "error":
            self._set_fault(f"rosbridge server error{about}: {text}", self._clock())
        elif level == "warning":
            with self._lock:
                self._warning = f"rosbridge server warning{about}: {text}"

    def _set_fault(self, fault: str, now: float) -> None:
        with self._lock:
            new = fault != self._fault or now - self._fault_t >= FAULT_HOLD_S
            self._fault, self._fault_t = fault, now
        if new:
            log.warning("rosbridge: %s: holding the robot", fault)

    async def _watchdog(self) -> None:
        limit = self._cfg.watchdog_s
        grace = self._cfg.connect_timeout_s
        while True:
            await asyncio.sleep(WATCHDOG_PERIOD_S)
            now = self._clock()
            with self._lock:
                stale = []
                last_of = {self._topics.joint_state: self._joint, self._topics.odom: self._odom}
                for topic in self._topics.state:
                    last = last_of[topic]
                    if topic in self._fresh and last is not None and now - last[-1] > limit:
                        stale.append(f"{topic} silent for {now - last[-1]:.2f} s")
                since = now - self._connected_t if self._connected_t is not None else 0.0
                if since > grace:
                    stale += [f"no message on {t} within {grace:g} s of connecting"
                              for t in self._missing_topics()]
                if self._last_send_t is not None and now - self._last_send_t > limit:
                    stale.append(f"control loop stalled for {now - self._last_send_t:.2f} s")
                trip = "watchdog: " + "; ".join(stale) if stale else ""
                newly = trip and not self._trip
                self._trip = trip
                holding = bool(self._hold_reason(now))
            if newly:
                self.trips += 1
                log.warning("%s: sending zero velocities", trip)
            if holding and self._ws is not None:
                self.zero_batches += 1
                self._enqueue(self._zero_messages())
