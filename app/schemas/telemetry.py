"""The telemetry frame (``/api/state``, the WebSocket), obstacles and recordings."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import Field

from sloshless.app.schemas.base import (
    Joints,
    Quat,
    Response,
)
from sloshless.app.schemas.health import BridgeHealth
from sloshless.controller.obstacles import Obstacle
from sloshless.sims.goal_queue import GoalStatus


class BaseFrame(Response):
    x: float = Field(description="m, world")
    y: float = Field(description="m, world")
    yaw: float = Field(description="rad")
    v: float = Field(description="forward speed, m/s (base_link x)")
    omega: float = Field(description="yaw rate, rad/s")
    vy: float = Field(0.0, description="sideways speed, m/s (base_link y; an omni base's, else 0)")


class ArmFrame(Response):
    q: Joints = Field(description="joint angles, rad, root to tip (the joints of GET /api/robot)")
    dq: Joints = Field(description="joint rates, rad/s, root to tip")


class TrayFrame(Response):
    position: list[float] = Field(description="tray frame origin in the world, m")
    quaternion: Quat = Field(description="R_world_tray as [w, x, y, z]")
    tilt_deg: float = Field(description="angle of the tray normal from world z, deg")
    speed_mps: float = Field(description="m/s")
    acc_mps2: float = Field(description="magnitude of the tray's acceleration, m/s^2")


class CupFrame(Response):
    position: list[float] = Field(description="cup bottom centre in the world, m")
    quaternion: Quat = Field(description="R_world_cup as [w, x, y, z]")
    slip_m: float = Field(description="distance slid on the tray since reset, m")
    tilt_deg: float = Field(description="cup axis relative to the tray normal, deg")
    fell: bool


class WaterFrame(Response):
    slosh_deg: float = Field(description="free-surface tilt relative to the cup, deg")
    wall_rise_m: float = Field(description="rise of the surface at the wall, m")
    spill_margin: float = Field(description="1 - rise / freeboard: 1 calm, <= 0 spilled")
    spilled: bool = Field(description="has spilled since reset")
    surface_normal: list[float] = Field(description="free-surface normal in the world")


class ObjectWaterFrame(Response):
    """The water in one container."""

    slosh_deg: float = Field(description="free-surface tilt relative to the container, deg")
    spill_margin: float = Field(description="1 - rise / freeboard: 1 calm, <= 0 spilled")
    wall_rise_m: float = Field(description="rise of the surface at the wall, m")
    normal: list[float] = Field(description="free-surface upward normal, world frame")
    rise_azimuth_deg: float = Field(description="where the surface is highest at the wall: deg "
                                    "from the container's x axis (the tray's), counter-clockwise")
    spilled: bool = Field(description="has spilled since reset")


class ObjectFrame(Response):
    """One object on the tray. Observed on the twin; on a real robot (``observed`` false) it is
    drawn where it should stand and ``slip_m``, ``tilt_deg`` and ``fell`` are unknown (null),
    its water estimated from the container's motion."""

    name: str
    shape: Literal["cylinder", "box"]
    observed: bool = Field(True, description="measured (the twin), not inferred")
    position: list[float] = Field(description="base centre in the world, m")
    quat_wxyz: Quat = Field(description="R_world_object as [w, x, y, z]")
    slip_m: float | None = Field(description="distance slid on its support since reset, m")
    tilt_deg: float | None = Field(description="its axis relative to the tray normal, deg")
    fell: bool | None
    water: ObjectWaterFrame | None = Field(None, description="liquids only")


class ObstacleFrame(Response):
    """One obstacle now (``controller.obstacles``): where it is and how it moves, world frame."""

    name: str
    shape: Literal["sphere", "cylinder", "box"]
    position: list[float] = Field(description="m: a sphere's centre, a cylinder's or box's base "
                                  "centre")
    velocity: list[float] = Field(description="m/s")
    radius: float | None = Field(None, description="sphere, cylinder: m")
    height: float | None = Field(None, description="cylinder: m")
    size: list[float] | None = Field(None, description="box: x, y, z extents, m")
    clearance_m: float = Field(description="distance to the robot's covering spheres now, m "
                               "(controller.robot_spheres; <= 0: touching)")


class ObstaclesResponse(Response):
    """The obstacles (``GET`` / ``POST /api/obstacles``, ``PUT`` / ``DELETE
    /api/obstacles/{name}``), their motion in the bridge's clock: ``launch_t`` is bridge time (a
    request's ``launch_t`` counts from when it arrives)."""

    obstacles: list[Obstacle]
    t: float = Field(description="bridge time now, s")
    applied_to: list[str] = Field(default_factory=list)


class ControllerFrame(Response):
    name: str | None
    status: str = Field(description="ok, fallback, idle, failed")
    solve_ms: float
    message: str = ""
    preparing: str | None = Field(
        None, description="the controller the next goal waits for, pending, while it is built "
        "(the NMPC compiles its problem once per payload: seconds, tens of seconds cold) or "
        "while the goal's path is planned (tenths of a second)")
    preparing_step: Literal["build", "plan"] | None = Field(
        None, description="what the next goal waits for: its controller's build, or its path's "
        "plan (the NMPC's placement, arm turn and base path)")
    preparing_s: float | None = Field(
        None, description="how long the next goal has waited for this step so far, s (the "
        "robot's clock)")


class GoalRef(Response):
    id: str
    status: GoalStatus


class LoopFrame(Response):
    late_ms: float = Field(description="lateness of the tick that produced this frame, ms")
    on_time: bool


class TelemetryFrame(Response):
    """One telemetry frame (``GET /api/state`` and each ``/ws/telemetry`` message).

    ``objects`` has every object of the payload, in payload order; ``cup`` and ``water`` describe
    the first object (``cup`` null when the bridge cannot observe it: a real robot without a cup
    tracker; ``water`` null when the first object holds none).
    """

    type: Literal["telemetry"] = "telemetry"
    seq: int = Field(description="frame counter since start")
    t: float = Field(description="bridge time, s")
    base: BaseFrame
    arm: ArmFrame
    tray: TrayFrame
    cup: CupFrame | None
    water: WaterFrame | None
    objects: list[ObjectFrame] = Field(default_factory=list, description="every object, in "
                                       "payload order")
    controller: ControllerFrame
    goal: GoalRef | None
    estop: bool
    bridge: BridgeHealth
    loop: LoopFrame
    predicted_tray_path: list[list[float]] = Field(
        default_factory=list, description="the controller's predicted tray positions, m, world")
    obstacles: list[ObstacleFrame] = Field(default_factory=list, description="every obstacle")
    min_clearance_m: float | None = Field(
        None, description="smallest obstacle clearance now, m (null: no obstacles)")




class RecordingInfo(Response):
    """One MCAP recording in the data directory (``GET /api/recordings``)."""

    id: str = Field(description="download it from GET /api/recordings/{id}")
    size_bytes: int = Field(description="bytes")
    modified_at: datetime = Field(description="last write, UTC")
    recording: bool = Field(description="the service is writing it now (flushed every "
                            "recording.flush_s: the file so far opens, without a summary)")
    finished: bool = Field(description="complete, with its summary (index)")
    recovered: bool = Field(False, description="cut off by a crash and recovered at start-up")


class RecordingList(Response):
    """The recordings, oldest first, and the limits retention keeps them within."""

    recordings: list[RecordingInfo]
    total_bytes: int = Field(description="bytes, all recordings")
    max_total_bytes: int = Field(description="retention deletes the oldest beyond this, bytes")
    max_file_bytes: int = Field(description="a recording is split at this size, bytes")
    keep_days: float | None = Field(description="retention deletes recordings older than this, "
                                    "days")
    enabled: bool = Field(description="whether this service records")

