"""The messages of a recording (besides telemetry), shared by the runner and the service.

Topics (each a JSON channel whose schema is the model's):

- ``/commands`` (:class:`CommandMsg`): what was sent to the robot each control tick.
- ``/goals`` (:class:`GoalEventMsg`): a goal's status each time it changes.
- ``/estop`` (:class:`EstopMsg`): e-stop engaged or released.
- ``/faults`` (:class:`FaultMsg`): a fault appearing or clearing.
- ``/controller/predicted_path`` (``foxglove.PosesInFrame``, protobuf, Foxglove's SDK): the
  controller's predicted tray path (its 3D panel draws it).

With :func:`declare_foxglove_channels` also the robot, payload, obstacles and goal in Foxglove's
own schemas (:mod:`sims.foxglove_scene`: ``/tf``, ``/scene/payload``, ``/scene/obstacles``,
``/scene/goal``, ``/robot_description`` and the URDF as the attachment ``robot.urdf``).

SI units, world frame z up; times ``t`` are the robot's (bridge or simulated) clock, s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from foxglove.messages import PosesInFrame
from pydantic import BaseModel, ConfigDict, Field

from sloshless.sims import foxglove_scene as fox
from sloshless.sims.foxglove_scene import FoxgloveScene, plan_message
from sloshless.sims.recording import McapRecorder, model_schema

COMMANDS = "/commands"
GOALS = "/goals"
ESTOP = "/estop"
FAULTS = "/faults"
PREDICTED_PATH = fox.PREDICTED_PATH
TELEMETRY = "/telemetry"


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CommandMsg(_Msg):
    """One control tick's command."""

    t: float = Field(description="robot clock, s")
    v: float = Field(description="base forward speed, m/s")
    omega: float = Field(description="base turn rate, rad/s")
    dq: list[float] = Field(description="arm joint rates j1..j6, rad/s")
    source: str = Field(description="controller name, 'brake' (e-stop), 'hold' or 'zero'")


class GoalEventMsg(_Msg):
    """A goal changed status."""

    t: float = Field(description="robot clock, s")
    id: str
    status: str = Field(description="pending, active, reached, failed, canceled or aborted")
    reason: str | None = Field(None, description="why it failed (status failed)")
    message: str = ""
    position: list[float] = Field(description="tray goal in the world, m")
    yaw: float = Field(description="tray goal heading, rad")
    controller: str


class EstopMsg(_Msg):
    """The e-stop engaged or released."""

    t: float = Field(description="robot clock, s")
    engaged: bool
    reason: str = ""


class FaultMsg(_Msg):
    """A fault appeared (``active``) or cleared."""

    t: float = Field(description="robot clock, s")
    active: bool
    source: str = Field(description="'loop', 'bridge', 'controller' or 'recorder'")
    message: str = ""


def predicted_path_msg(t_s: float, path: Any) -> PosesInFrame | None:
    """The finite rows of a predicted path (N x 3, world, m) as Foxglove's ``PosesInFrame``
    stamped ``t_s`` (s); None when it has none."""
    return plan_message(int(round(t_s * 1e9)), path)


def command_msg(t_s: float, cmd: Any, source: str) -> CommandMsg:
    """A :class:`controller.interface.Command` as :class:`CommandMsg`."""
    return CommandMsg(t=t_s, v=float(cmd.v), omega=float(cmd.omega),
                      dq=[float(x) for x in np.asarray(cmd.dq, float)], source=source)


def declare_event_channels(rec: McapRecorder) -> None:
    """Declare the topics above on ``rec``."""
    rec.add_channel(COMMANDS, "sloshless.Command", model_schema(CommandMsg))
    rec.add_channel(GOALS, "sloshless.GoalEvent", model_schema(GoalEventMsg))
    rec.add_channel(ESTOP, "sloshless.Estop", model_schema(EstopMsg))
    rec.add_channel(FAULTS, "sloshless.Fault", model_schema(FaultMsg))
    rec.add_foxglove_channel(PREDICTED_PATH, PosesInFrame)


def declare_foxglove_channels(rec: McapRecorder, scene: FoxgloveScene,
                              log_time_ns: int = 0) -> None:
    """Declare the Foxglove topics of :mod:`sims.foxglove_scene` on ``rec``, and record the
    robot's URDF: latched on ``/robot_description`` and attached as ``robot.urdf``."""
    for topic, message_type in fox.FOXGLOVE_TOPICS.items():
        rec.add_foxglove_channel(topic, message_type)
    rec.add_channel(fox.ROBOT_DESCRIPTION, "std_msgs/String", fox.ROBOT_DESCRIPTION_SCHEMA)
    rec.log(fox.ROBOT_DESCRIPTION, scene.robot_description(), log_time_ns, latched=True)
    rec.add_attachment("robot.urdf", scene.tree.urdf.encode(), "application/xml", log_time_ns)
