"""MoveIt's plans, checked and retimed, over rosbridge: the service's answer to a MoveIt user.

MoveIt publishes every plan it makes as a ``moveit_msgs/DisplayTrajectory`` on
``/display_planned_path``. :class:`MoveItRelay` subscribes to that topic on a rosbridge v2 server
(its own connection, beside the robot bridge's, from the API process: the retiming never runs
in the control loop's process), and for each plan, one at a time (a plan that arrives while one
is being retimed replaces the one waiting, never queues):

- joins the plan's ``trajectory[*].joint_trajectory`` segments into one MoveIt
  ``JointTrajectory`` (the arm's joints by name; a non-empty ``multi_dof_joint_trajectory`` is
  refused: give the base as joints);
- retimes it for the payload the service carries (:func:`controller.retime.retime`: the same
  path, as fast as the robot and every contact allow with the water kept in);
- publishes the verdict as a ``std_msgs/String`` of JSON on ``verdict_topic``
  (:class:`RelayVerdict`: whether the plan as timed passes, whether the retimed one does, both
  durations, the plan's first violation) and the retimed ``trajectory_msgs/JointTrajectory``
  (ROS 2 durations) on ``retimed_topic``, so that the user's controller runs the spill-free
  timing.

A plan that cannot be read or retimed gets a verdict with ``error`` set (one line) and no
trajectory. The connection is opened again after a loss, with a growing delay.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import threading
from collections.abc import Callable
from typing import Any

from pydantic import BaseModel, Field, ValidationError
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, WebSocketException

from sloshless.app.bridges import rosbridge_msgs as msgs
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest
from sloshless.controller.validation import format_validation_error

log = logging.getLogger(__name__)

DISPLAY_TRAJECTORY = "moveit_msgs/DisplayTrajectory"
JOINT_TRAJECTORY = "trajectory_msgs/JointTrajectory"
STRING = "std_msgs/String"
RECONNECT_MIN_S = 0.5
RECONNECT_MAX_S = 10.0


class RelayVerdict(BaseModel):
    """What the relay says of one plan (published as JSON on ``verdict_topic``).

    Attributes:
        seq: the plan's number since the relay started (1, 2, ...).
        passes: the plan as MoveIt timed it passes the check (nothing spills, slides, tips or
            breaks a limit).
        retimed_passes: the retimed plan passes (it is published only then).
        duration_s: the plan's duration as MoveIt timed it, s.
        retimed_duration_s: the retimed plan's, s.
        first_violation: the plan's first violation, ``kind (detail) at T s``.
        solve_ms: the retiming's wall time, ms.
        error: why the plan could not be read or retimed (one line), else empty.
    """

    seq: int
    passes: bool = False
    retimed_passes: bool = False
    duration_s: float | None = Field(None, description="s")
    retimed_duration_s: float | None = Field(None, description="s")
    first_violation: str = ""
    solve_ms: float | None = Field(None, description="ms")
    error: str = ""


def plan_request(display: Any) -> TrajectoryCheckRequest:
    """The check request of a ``moveit_msgs/DisplayTrajectory`` message (its segments joined,
    each after the last, on one clock).

    Raises:
        ValueError: not a DisplayTrajectory, no points, a base given as multi-DOF joints, or a
            trajectory the check refuses (one line).
    """
    if not isinstance(display, dict) or not isinstance(display.get("trajectory"), list):
        raise ValueError("not a moveit_msgs/DisplayTrajectory (no 'trajectory' list)")
    names: list[str] | None = None
    points: list[dict[str, Any]] = []
    offset = 0.0
    for i, seg in enumerate(display["trajectory"]):
        if not isinstance(seg, dict):
            raise ValueError(f"trajectory[{i}]: not a moveit_msgs/RobotTrajectory")
        multi = seg.get("multi_dof_joint_trajectory") or {}
        if isinstance(multi, dict) and (multi.get("points") or multi.get("joint_names")):
            raise ValueError(f"trajectory[{i}].multi_dof_joint_trajectory: not supported; give "
                             "the base as joints base_x, base_y, base_yaw")
        jt = seg.get("joint_trajectory")
        if not isinstance(jt, dict):
            raise ValueError(f"trajectory[{i}].joint_trajectory: missing")
        seg_names = list(jt.get("joint_names") or [])
        if names is None:
            names = seg_names
        elif seg_names != names:
            raise ValueError(f"trajectory[{i}]: other joints than trajectory[0]'s")
        seg_points = list(jt.get("points") or [])
        last = offset
        for k, p in enumerate(seg_points):
            if not isinstance(p, dict):
                raise ValueError(f"trajectory[{i}].points[{k}]: not a point")
            t = offset + _seconds(p.get("time_from_start"), f"trajectory[{i}].points[{k}]")
            if points and k == 0 and t <= points[-1]["time_from_start"]:
                continue  # the segment starts where the last one ended: that point once
            points.append({**p, "time_from_start": t})
            last = t
        offset = last
    if not points:
        raise ValueError("the plan has no points")
    try:
        return TrajectoryCheckRequest.model_validate(
            {"joint_trajectory": {"joint_names": names, "points": points}})
    except ValidationError as exc:
        raise ValueError(format_validation_error(exc)) from None


def _seconds(d: Any, where: str) -> float:
    """A ROS duration (``{sec, nanosec}``, ``{secs, nsecs}`` or a number) in s."""
    if isinstance(d, int | float) and not isinstance(d, bool):
        return float(d)
    if isinstance(d, dict):
        sec = d.get("sec", d.get("secs", 0))
        nsec = d.get("nanosec", d.get("nsecs", 0))
        if isinstance(sec, int) and isinstance(nsec, int):
            return sec + nsec * 1e-9
    raise ValueError(f"{where}.time_from_start: not a ROS duration")


def joint_trajectory_msg(traj: Any, frame_id: str = "") -> dict[str, Any]:
    """A ``trajectory_msgs/JointTrajectory`` (ROS 2 durations) of our JointTrajectory."""
    points = []
    for p in traj.points:
        t = float(p.t)
        sec = int(t)
        points.append({"positions": list(p.positions), "velocities": list(p.velocities or []),
                       "accelerations": list(p.accelerations or []), "effort": [],
                       "time_from_start": {"sec": sec, "nanosec": int(round((t - sec) * 1e9))}})
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
            "joint_names": list(traj.joint_names), "points": points}


class MoveItRelay:
    """The relay (module docstring), on its own thread and event loop.

    Args:
        url: the rosbridge server's WebSocket URL.
        settings: the topics (:class:`app.settings.MoveItRelaySettings`).
        retime: ``request -> result`` (:func:`controller.retime.retime` with the service's
            robot and payload bound): the result has ``request``, ``duration_s``,
            ``original_duration_s``, ``solve_ms``, ``passes``, ``verdict`` and ``original``.
    """

    def __init__(self, url: str, settings: Any,
                 retime: Callable[[TrajectoryCheckRequest], Any]) -> None:
        self.url = url
        self.settings = settings
        self._retime = retime
        self._ids = itertools.count(1)
        self._seq = itertools.count(1)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="moveit-relay",
                                        daemon=True)
        self._ws: ClientConnection | None = None
        self._task: asyncio.Future | None = None
        self._closing = False
        self._pending: Any = None
        self._wake = threading.Event()
        self._worker = threading.Thread(target=self._work, name="moveit-retime", daemon=True)
        #: the verdicts published, newest last (the last 20)
        self.verdicts: list[RelayVerdict] = []
        self.connected = False

    def start(self) -> MoveItRelay:
        self._thread.start()
        self._worker.start()
        self._task = asyncio.run_coroutine_threadsafe(self._run(), self._loop)
        return self

    def close(self) -> None:
        self._closing = True
        self._wake.set()
        if self._task is not None:
            self._loop.call_soon_threadsafe(self._task.cancel)
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(self._close_ws(), self._loop).result(2.0)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(2.0)
        self._worker.join(2.0)

    async def _close_ws(self) -> None:
        if self._ws is not None:
            await self._ws.close()

    # ----------------------------------------------------------------- connection
    async def _run(self) -> None:
        delay = RECONNECT_MIN_S
        s = self.settings
        while not self._closing:
            try:
                async with connect(self.url, max_size=2**24) as ws:
                    for topic, kind in ((s.verdict_topic, STRING),
                                        (s.retimed_topic, JOINT_TRAJECTORY)):
                        await ws.send(json.dumps(msgs.advertise(topic, kind, self._id("adv"))))
                    await ws.send(json.dumps(msgs.subscribe(s.display_topic, DISPLAY_TRAJECTORY,
                                                            self._id("sub"))))
                    self._ws, self.connected, delay = ws, True, RECONNECT_MIN_S
                    async for raw in ws:
                        self._on_message(raw)
            except (ConnectionClosed, WebSocketException, OSError, TimeoutError) as exc:
                log.info("moveit relay: %s: %s", self.url, exc)
            self._ws, self.connected = None, False
            if self._closing:
                return
            await asyncio.sleep(delay)
            delay = min(2 * delay, RECONNECT_MAX_S)

    def _id(self, op: str) -> str:
        return f"sloshless-moveit:{op}:{next(self._ids)}"

    def _on_message(self, raw: str | bytes) -> None:
        try:
            op = json.loads(raw)
        except ValueError:
            return
        if isinstance(op, dict) and op.get("op") == "publish" \
                and op.get("topic") == self.settings.display_topic:
            self._pending = op.get("msg")  # the newest plan replaces one still waiting
            self._wake.set()

    def _publish(self, topic: str, msg: dict[str, Any]) -> None:
        text = json.dumps(msgs.publish(topic, msg))
        ws = self._ws
        if ws is not None:
            asyncio.run_coroutine_threadsafe(ws.send(text), self._loop)

    # ----------------------------------------------------------------- the retiming
    def _work(self) -> None:
        from sloshless.app.runtime.priority import stay_ordinary

        stay_ordinary()  # a retiming computes for long
        while not self._closing:
            self._wake.wait()
            self._wake.clear()
            plan, self._pending = self._pending, None
            if plan is None or self._closing:
                continue
            verdict, retimed = self._answer(plan)
            self.verdicts = [*self.verdicts[-19:], verdict]
            if retimed is not None:  # first: a verdict saying it passes finds it sent
                self._publish(self.settings.retimed_topic, joint_trajectory_msg(retimed))
            self._publish(self.settings.verdict_topic,
                          {"data": verdict.model_dump_json()})

    def _answer(self, plan: Any) -> tuple[RelayVerdict, Any]:
        seq = next(self._seq)
        try:
            req = plan_request(plan)
            res = self._retime(req)
        except Exception as exc:  # every plan gets an answer, never a dead relay
            line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return RelayVerdict(seq=seq, error=line), None
        verdict = RelayVerdict(
            seq=seq, passes=not res.original.spills, retimed_passes=bool(res.passes),
            duration_s=res.original_duration_s, retimed_duration_s=res.duration_s,
            first_violation=res.original.first_violation(), solve_ms=res.solve_ms)
        return verdict, (res.request.joint_trajectory if res.passes else None)
