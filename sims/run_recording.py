"""``sloshless sim run --record FILE.mcap``: the runner's loop recorded to MCAP by a loop hook.

:class:`RunRecorder` is a :class:`sims.runner.LoopHook`: every control tick it records the twin's
snapshot (``/telemetry``, :class:`sims.telemetry.TwinTelemetry`: the runner's own telemetry,
whose fields differ from the service's frame), the command (``/commands``) and the controller's
predicted tray path (``/controller/predicted_path``, Foxglove's ``PosesInFrame``), and each goal
given and ended (``/goals``); and, in Foxglove's own schemas (:mod:`sims.foxglove_scene`), the
kinematic tree every tick (``/tf``), the payload with its water surfaces (``/scene/payload``),
the obstacles (``/scene/obstacles``), the goal (``/scene/goal``) and the robot's URDF
(``/robot_description`` and the attachment ``robot.urdf``). Times: ``log_time`` is the
simulated time in ns from the start of the run (files open in Foxglove at 1970-01-01, one
simulated second per second of the timeline).

The runner is not real time: when the writer falls behind, logging waits for it instead of
dropping messages.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from sloshless.controller.interface import Command, ControllerInfo
from sloshless.sims import record_messages as topics
from sloshless.sims.foxglove_scene import FoxgloveScene, ObjectPose
from sloshless.sims.loop import TrayObservation
from sloshless.sims.recording import McapRecorder
from sloshless.sims.scenario import GoalSpec
from sloshless.sims.telemetry import TwinTelemetry


def dataclass_schema(cls: type) -> dict[str, Any]:
    """A JSON schema of a dataclass from its type hints (numpy arrays: arrays of numbers)."""
    hints = typing.get_type_hints(cls)
    return {"type": "object", "title": cls.__name__,
            "properties": {f.name: _type_schema(hints[f.name]) for f in dataclasses.fields(cls)}}


def _type_schema(tp: Any) -> dict[str, Any]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = [_type_schema(a) for a in typing.get_args(tp)]
        return {"anyOf": options}
    if origin is list:
        (item,) = typing.get_args(tp)
        return {"type": "array", "items": _type_schema(item)}
    if tp is type(None):
        return {"type": "null"}
    if tp is np.ndarray:
        return {"type": "array", "items": {"type": "number"}}
    if dataclasses.is_dataclass(tp):
        return dataclass_schema(tp)
    simple = {bool: "boolean", int: "integer", float: "number", str: "string"}
    if tp in simple:  # non-finite floats are written as null
        return {"type": [simple[tp], "null"]} if tp is float else {"type": simple[tp]}
    raise TypeError(f"no JSON schema for {tp!r}")


class RunRecorder:
    """Records a runner's run to ``path`` (a loop hook; close it when the run is over).

    Args:
        path: the MCAP file (written over).
        scenario: the scenario's name (file metadata).
        controller: the controller's name (the commands' ``source``).
        flush_s: how often the file is flushed, s of wall time.
    """

    def __init__(self, path: Path, scenario: str, controller: str,
                 flush_s: float = 0.5) -> None:
        self.controller = controller
        self.rec = McapRecorder(Path(path), flush_s=flush_s, block=True, metadata={
            "scenario": scenario, "controller": controller,
            "clock": "log_time: simulated time from the start of the run, ns; t fields: s"})
        self.rec.add_channel(topics.TELEMETRY, "sloshless.TwinTelemetry",
                             dataclass_schema(TwinTelemetry))
        topics.declare_event_channels(self.rec)
        self._twin = None
        self._scene: FoxgloveScene | None = None
        self._t = 0.0

    @staticmethod
    def _ns(t_s: float) -> int:
        return int(round(t_s * 1e9))

    def __call__(self, obs: TrayObservation, controller: Any, twin: Any) -> None:
        tel = twin.telemetry()
        self._t = float(tel.t)
        ns = self._ns(tel.t)
        if self._scene is None or self._twin is not twin:
            self._twin = twin
            self._scene = FoxgloveScene(twin.robot, lambda: twin.payload)
            topics.declare_foxglove_channels(self.rec, self._scene, ns)
        self.rec.log(topics.TELEMETRY, tel.to_dict(), ns)
        for topic, message in self._scene.state(
                ns, (tel.base_x, tel.base_y, tel.base_yaw), tel.q, twin_objects(tel),
                twin_obstacles(twin, tel.t)):
            self.rec.log(topic, message, ns)

    def after_step(self, obs: TrayObservation, cmd: Command, info: ControllerInfo) -> None:
        ns = self._ns(obs.t)
        self.rec.log(topics.COMMANDS, topics.command_msg(obs.t, cmd, self.controller), ns)
        path = topics.predicted_path_msg(obs.t, info.predicted_tray_path)
        if path is not None:
            self.rec.log(topics.PREDICTED_PATH, path, ns)

    def goal_event(self, index: int, goal: GoalSpec, status: str, t: float,
                   message: str) -> None:
        reason = None
        if status == "timeout":  # as the service reports it
            status, reason = "failed", "timeout"
        self.rec.log(topics.GOALS, topics.GoalEventMsg(
            t=t, id=f"goal{index}", status=status, reason=reason, message=message,
            position=list(goal.position), yaw=goal.yaw, controller=self.controller),
            self._ns(t))
        if self._scene is not None:
            for topic, msg in self._scene.goal(self._ns(t), f"goal{index}", status,
                                               goal.position, goal.yaw):
                self.rec.log(topic, msg, self._ns(t))

    def close(self) -> None:
        """Write everything and finish the file."""
        self.rec.close()
        if self.rec.stats.error:
            raise OSError(f"recording {self.rec.path}: {self.rec.stats.error}")


def twin_objects(tel: TwinTelemetry) -> list[ObjectPose]:
    """The payload objects of a twin snapshot, their water normals in the world."""
    return [ObjectPose(o.name, o.p_world, o.quat_world_wxyz,
                       Rotation.from_quat(np.roll(o.quat_world_wxyz, -1)).apply(o.water_normal)
                       if o.liquid else None)
            for o in tel.objects]


def twin_obstacles(twin: Any, t: float) -> list[dict[str, Any]]:
    """The twin's obstacles where they are at ``t`` (s): name, shape, position (world, m) and
    dimensions."""
    return [{"name": ob.name, "shape": ob.shape, "position": ob.position_at(t),
             "radius": ob.radius, "height": ob.height, "size": ob.size}
            for ob in twin.obstacles]
