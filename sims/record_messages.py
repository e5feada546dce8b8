"""The messages of a recording (besides telemetry), shared by the runner and the service.

Topics (each a JSON channel whose schema is the model's):

- ``/commands`` (:class:`CommandMsg`): what was sent to the robot each control tick.
- ``/goals`` (:class:`GoalEventMsg`): a goal's status each time it changes.
- ``/estop`` (:class:`EstopMsg`): e-stop engaged or released.
- ``/faults`` (:class:`FaultMsg`): a fault appearing or clearing.
- ``/controller/predicted_path`` (:class:`PosesInFrame`): the controller's predicted tray path,
  as Foxglove's ``foxglove.PosesInFrame`` (its 3D panel draws it).

SI units, world frame z up; times ``t`` are the robot's (bridge or simulated) clock, s.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from sims.recording import McapRecorder, model_schema

COMMANDS = "/commands"
GOALS = "/goals"
ESTOP = "/estop"
FAULTS = "/faults"
PREDICTED_PATH = "/controller/predicted_path"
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


class Time(_Msg):
    """Foxglove's time: ``sec`` + ``nsec`` ns."""

    sec: int
    nsec: int


class Vector3(_Msg):
    x: float
    y: float
    z: float


class Quaternion(_Msg):
    """Foxglove's order, ``x, y, z, w``."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


class Pose(_Msg):
    position: Vector3
    orientation: Quaternion = Quaternion()


class PosesInFrame(_Msg):
    """``foxglove.PosesInFrame``: the predicted tray positions (orientation not predicted:
    identity), frame ``world``."""

    timestamp: Time
    frame_id: str = "world"
    poses: list[Pose]


def foxglove_time(t_s: float) -> Time:
    ns = int(round(t_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def predicted_path_msg(t_s: float, path: Any) -> PosesInFrame | None:
    """The finite rows of a predicted path (N × 3, world, m) as :class:`PosesInFrame`; None when
    it has none."""
    arr = np.asarray(path, float).reshape(-1, 3)
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if not len(arr):
        return None
    return PosesInFrame(timestamp=foxglove_time(t_s), poses=[
        Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))) for p in arr])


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
    rec.add_channel(PREDICTED_PATH, "foxglove.PosesInFrame", model_schema(PosesInFrame))
