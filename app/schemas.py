"""Every REST body and the WebSocket telemetry frame, as pydantic models.

Requests are strict: numbers must be JSON numbers (no strings, no booleans), finite (``NaN`` and
``Infinity``, which Python's JSON parser accepts, are rejected), arrays have exact lengths, and
unknown fields are errors. Responses are separate models.

Conventions: SI units (m, rad, s) except fields named ``*_deg`` (degrees) and ``*_ms``
(milliseconds). World frame z up. Quaternions are ``[w, x, y, z]``. Times ``t`` are the bridge's
clock (the twin's simulated time, or the robot's), s.

The trajectory check's request and verdict (``TrajectoryCheckRequest``, ``CheckResult``) are
defined with the checker in :mod:`controller.trajectory_schema` and re-exported here.
"""

from __future__ import annotations

import re
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from controller.cup import CupConfig
from controller.obstacles import Obstacle
from controller.payload import MAX_OBJECTS, Payload, PayloadError, PayloadObject
from controller.trajectory_schema import CheckResult, TrajectoryCheckRequest
from sims.goal_queue import FailReason, GoalStatus

Num = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Vec3 = Annotated[list[Num], Field(min_length=3, max_length=3)]
Quat = Annotated[list[float], Field(min_length=4, max_length=4, description="[w, x, y, z]")]
Seconds = Annotated[float, Field(strict=True, gt=0.0, le=3600.0, allow_inf_nan=False)]
Joints = Annotated[list[float], Field(min_length=6, max_length=6)]



class Request(BaseModel):
    """Base of request bodies: unknown fields and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Response(BaseModel):
    """Base of response bodies and frames."""

    model_config = ConfigDict(extra="forbid")


# ----------------------------------------------------------------------------- errors
class FieldError(Response):
    """One rejected input."""

    field: str = Field(description="dotted path of the field, e.g. 'position.2'")
    reason: str


class ErrorResponse(Response):
    """Body of every 4xx/5xx answer."""

    detail: str = Field(description="human-readable summary naming the field and the reason")
    errors: list[FieldError] = Field(default_factory=list)


# ----------------------------------------------------------------------------- goals
class GoalRequest(Request):
    """``POST /api/goals``: where the tray frame origin should go, level, with a heading."""

    position: Vec3 = Field(description="tray frame origin in the world, m")
    yaw: Num = Field(0.0, description="tray heading about world z, rad")
    controller: str | None = Field(None, description="nmpc, baseline or rl; default: the "
                                   "service's")
    queue: bool = Field(False, strict=True, description="run after the current goals instead "
                        "of preempting them")
    timeout_s: Seconds | None = Field(None, description="time limit once active, s; default: "
                                      "the service's")


class GoalResponse(Response):
    """A goal and its progress."""

    id: str
    status: GoalStatus
    reason: FailReason | None = Field(None, description="why it failed (status 'failed')")
    message: str = ""
    position: list[float] = Field(description="tray frame origin in the world, m")
    yaw: float = Field(description="rad")
    controller: str
    queue: bool
    timeout_s: float
    created_t: float = Field(description="bridge time when posted, s")
    started_t: float | None = Field(None, description="bridge time when it became active, s")
    finished_t: float | None = Field(None, description="bridge time when it ended, s")
    distance_m: float | None = Field(None, description="tray distance to the goal when last "
                                     "active, m")


class EstopResponse(Response):
    """``POST /api/estop`` and ``/api/estop/release``."""

    estop: bool
    aborted: list[str] = Field(default_factory=list, description="ids of goals aborted")


# ----------------------------------------------------------------------------- twin
class ResetResponse(Response):
    """``POST /api/reset``: the twin is back at the scenario's start."""

    t: float
    base_pose: list[float] = Field(description="(x, y, yaw), m, m, rad")
    q: list[float] = Field(description="arm joint angles, rad")
    canceled: list[str] = Field(default_factory=list, description="ids of goals canceled")
    obstacles_removed: list[str] = Field(
        default_factory=list, description="obstacles added while running that the robot, back "
        "at its start, would be inside (removed)")


class CupRequest(CupConfig):
    """``PUT /api/cup``: the cup for the twin and the controllers (see ``CupConfig``).

    Strict like every request: numbers must be JSON numbers (``"0.04"`` and ``true`` are
    errors). Fields left out take ``CupConfig``'s defaults, not the current cup's values
    (``PUT`` replaces the whole cup).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class CupResponse(Response):
    """The cup now in use, with derived quantities."""

    cup: CupConfig
    water_mass_kg: float
    freeboard_m: float = Field(description="rim above the calm surface, m")
    applied_to: list[str] = Field(description="what took the new cup: bridge, controllers")


#: The waiter payload: a cup of water, a bottle, an espresso cup of water on a saucer (the
#: example of ``PUT /api/payload``; the payload of ``sims/scenarios/waiter.yaml``, a test keeps
#: the two equal). Positions in the support's top-face frame, m.
WAITER_PAYLOAD: list[dict[str, Any]] = [
    {"name": "left", "shape": "cylinder", "radius": 0.035, "height": 0.10, "mass": 0.05,
     "friction": 0.5, "position": [-0.09, 0.06], "fill_height": 0.07},
    {"name": "bottle", "shape": "cylinder", "radius": 0.035, "height": 0.255, "mass": 0.827,
     "friction": 0.26, "position": [-0.09, -0.06]},
    {"name": "saucer", "shape": "cylinder", "radius": 0.065, "height": 0.012, "mass": 0.15,
     "friction": 0.4, "position": [0.065, 0.0]},
    {"name": "espresso", "shape": "cylinder", "radius": 0.03, "height": 0.07, "mass": 0.08,
     "friction": 0.35, "on": "saucer", "position": [0.0, 0.0], "fill_height": 0.045},
]

_NUMBER_FIELDS = ("radius", "height", "mass", "com_height", "friction", "fill_height",
                  "damping_ratio")
_CHECK_MESSAGE = re.compile(r"^payload\[(\d+)\] \(([^)]*)\): (\w+): (.*)$", re.S)
_FIELD_MESSAGE = re.compile(r"^(\w+): (.*)$", re.S)


class PayloadObjectRequest(PayloadObject):
    """One object of ``PUT /api/payload`` (see :class:`controller.payload.PayloadObject`).

    Strict like every request: numbers must be JSON numbers (``"0.04"`` and ``true`` are
    errors), ``position`` two of them, ``size`` three.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              populate_by_name=True)

    @model_validator(mode="before")
    @classmethod
    def _json_numbers(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        for key in _NUMBER_FIELDS:
            v = data.get(key)
            if isinstance(v, bool | str):
                raise ValueError(f"{key}: must be a JSON number, not {type(v).__name__}")
        for key in ("position", "size"):
            v = data.get(key)
            if v is not None and not isinstance(v, list):
                raise ValueError(f"{key}: must be an array of numbers")
            if isinstance(v, list) and any(isinstance(x, bool | str) or x is None for x in v):
                raise ValueError(f"{key}: must be an array of JSON numbers")
        return data


def _named(objects: list[Any], i: int) -> str:
    """``'name'`` of the ``i``-th raw object, if it has one."""
    o = objects[i] if 0 <= i < len(objects) else None
    name = o.get("name") if isinstance(o, dict) else getattr(o, "name", None)
    return f"{name!r}" if isinstance(name, str) and name else f"#{i}"


def payload_error_field(message: str, objects: list[Any]) -> tuple[str, str]:
    """``(field, reason)`` of a payload-wide check's message (``payload[i] (name): field: why``):
    field ``objects.<i>.<field>``, reason ``object 'name': why``."""
    m = _CHECK_MESSAGE.match(message)
    if m is None:
        return "objects", message
    i, name, field, why = int(m[1]), m[2], m[3], m[4]
    return f"objects.{i}.{field}", f"object {name!r}: {why}"


def object_error_field(loc: list[Any], reason: str, objects: list[Any]) -> tuple[str, str]:
    """``(field, reason)`` of a validation error inside ``objects.<i>``: the reason names the
    object, and an object-level message ``field: why`` moves the field into the path."""
    i = loc[1] if len(loc) > 1 and isinstance(loc[1], int) else None
    if i is None:
        return ".".join(str(p) for p in loc), reason
    path = [str(p) for p in loc]
    if len(loc) == 2:
        m = _FIELD_MESSAGE.match(reason)
        if m is not None and m[1] in PayloadObject.model_fields:
            path.append(m[1])
            reason = m[2]
    return ".".join(path), f"object {_named(objects, i)}: {reason}"


class PayloadRequest(Request):
    """``PUT /api/payload``: the objects on the tray, replacing the whole payload.

    The same validation as a scenario's ``payload:`` (:class:`controller.payload.Payload`):
    each object's fields, then the payload as a whole (unique names, ``on`` naming an object
    that exists and is no container of water, no cycles, every base within its support's top,
    on the tray, no overlaps). A plain list of objects is accepted too.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              json_schema_extra={"examples": [{"objects": WAITER_PAYLOAD}]})

    objects: list[PayloadObjectRequest] = Field(min_length=1, max_length=MAX_OBJECTS,
                                                description="the objects, bottom of a stack "
                                                "first or not: ``on`` names the support")

    @model_validator(mode="before")
    @classmethod
    def _from_list(cls, data: Any) -> Any:
        return {"objects": data} if isinstance(data, list) else data

    def to_payload(self) -> Payload:
        """The payload, validated as a whole.

        Raises:
            PayloadError: ``"payload[i] (name): field: why"``, the first problem (the route
                turns it into the field ``objects.<i>.<field>`` with :func:`payload_error_field`).
        """
        try:
            return Payload(objects=tuple(PayloadObject.model_validate(o.model_dump())
                                         for o in self.objects))
        except ValidationError as exc:
            err = exc.errors(include_url=False)[0]
            msg = str(err.get("msg", "invalid")).removeprefix("Value error, ")
            raise PayloadError(msg) from None


class ObjectInfo(Response):
    """One object of the payload with where it stands and what it holds."""

    name: str
    shape: Literal["cylinder", "box"]
    support: str = Field(description="what it stands on: 'tray' or another object's name")
    base_tray: list[float] = Field(description="base centre in the tray frame, m")
    liquid: bool = Field(description="holds water")
    water_mass_kg: float
    freeboard_m: float | None = Field(None, description="rim above the calm water, m (liquids)")


class PayloadResponse(Response):
    """``GET`` / ``PUT /api/payload``: the payload now in use."""

    objects: list[PayloadObject]
    placements: list[ObjectInfo]
    total_mass_kg: float = Field(description="all objects and water, kg")
    applied_to: list[str] = Field(default_factory=list,
                                  description="what took the new payload (PUT): bridge, "
                                  "controllers, telemetry")

    @classmethod
    def of(cls, payload: Payload, applied_to: list[str] | None = None) -> PayloadResponse:
        places = payload.placements()
        info = [ObjectInfo(name=o.name, shape=o.shape, support=o.on or "tray",
                           base_tray=[float(v) for v in places[i]], liquid=o.liquid,
                           water_mass_kg=o.water_mass,
                           freeboard_m=o.freeboard if o.liquid else None)
                for i, o in enumerate(payload.objects)]
        return cls(objects=list(payload.objects), placements=info,
                   total_mass_kg=payload.total_mass, applied_to=applied_to or [])


# ----------------------------------------------------------------------------- health
class LoopHealth(Response):
    """The fixed-rate control loop."""

    running: bool
    on_time: bool = Field(description="no tick in the last second was late by a period or more")
    rate_hz: float = Field(description="target rate, Hz")
    measured_hz: float = Field(description="ticks per second over the last second, Hz")
    late_ms_p95: float = Field(description="95th percentile tick lateness over the last second, "
                               "ms")
    late_ms_max: float = Field(description="worst lateness over the last second, ms")
    overruns: int = Field(description="ticks since start that were late by a period or more")
    ticks: int


class BridgeHealth(Response):
    """The robot bridge."""

    name: str
    connected: bool
    ok: bool = Field(description="state fresh and the watchdog not tripped")
    message: str = ""


class TrackHealth(Response):
    """One obstacle tracked by motion capture (``rosbridge.mocap.obstacles``)."""

    name: str
    topic: str
    state: Literal["ok", "stale", "missing"] = Field(
        description="ok: a pose within stale_s; stale: kept where it was, growing; missing: no "
        "pose yet (not an obstacle: its place is unknown)")
    age_s: float | None = Field(None, description="age of the last pose by its header stamp "
                                "(on this machine's clock), s; None: none yet")
    rate_hz: float = Field(0.0, description="poses per second over the fit window (by stamp), "
                           "0 unless ok, Hz")
    received: int = Field(0, description="poses taken")
    rejected: int = Field(0, description="poses refused (not readable, not finite, another "
                          "frame, out of order, a jump)")
    ballistic: bool = Field(False, description="flying: its fitted vertical acceleration is -g")
    message: str = Field("", description="why the last refused pose was refused")


class ViewerHealth(Response):
    """The viser 3D view."""

    enabled: bool
    port: int | None = None
    measured_hz: float = Field(0.0, description="scene updates per second, Hz")


class ControllerAvailability(Response):
    """Whether a controller can be used here."""

    name: str
    available: bool
    reason: str = ""


class HealthResponse(Response):
    """``GET /api/health``: liveness and whether the loop runs on time."""

    status: Literal["ok", "degraded"]
    loop: LoopHealth
    bridge: BridgeHealth
    viewer: ViewerHealth
    estop: bool
    default_controller: str
    controllers: list[ControllerAvailability]
    auth: bool = Field(description="a token is required for commands and telemetry")
    mocap: list[TrackHealth] = Field(default_factory=list, description="motion-capture "
                                     "tracks of obstacles (rosbridge bridge); a stale or missing "
                                     "one makes the status degraded")


# ----------------------------------------------------------------------------- telemetry
class BaseFrame(Response):
    x: float = Field(description="m, world")
    y: float = Field(description="m, world")
    yaw: float = Field(description="rad")
    v: float = Field(description="forward speed, m/s")
    omega: float = Field(description="yaw rate, rad/s")


class ArmFrame(Response):
    q: Joints = Field(description="joint angles 1..6, rad")
    dq: Joints = Field(description="joint rates 1..6, rad/s")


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


#: Every message type, for the round-trip schema test and the docs.
MESSAGES: tuple[type[BaseModel], ...] = (
    ErrorResponse, GoalRequest, GoalResponse, EstopResponse, ResetResponse, CupRequest,
    CupResponse, PayloadRequest, PayloadResponse, HealthResponse, TelemetryFrame,
    TrajectoryCheckRequest, CheckResult, ObstaclesResponse,
)


# ----------------------------------------------------------------------------- recordings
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
