"""Every REST body and the WebSocket telemetry frame, as pydantic models, by subject: the bases
(:mod:`~app.schemas.base`), goals and e-stop (:mod:`~app.schemas.goals`), the twin and its payload
(:mod:`~app.schemas.twin`), health (:mod:`~app.schemas.health`), and the telemetry frame,
obstacles and recordings (:mod:`~app.schemas.telemetry`); all importable from here.

Requests are strict: numbers must be JSON numbers (no strings, no booleans), finite (``NaN`` and
``Infinity``, which Python's JSON parser accepts, are rejected), arrays have exact lengths, and
unknown fields are errors. Responses are separate models.

Conventions: SI units (m, rad, s) except fields named ``*_deg`` (degrees) and ``*_ms``
(milliseconds). World frame z up. Quaternions are ``[w, x, y, z]``. Times ``t`` are the bridge's
clock (the twin's simulated time, or the robot's), s.

The trajectory check's request and verdict (``TrajectoryCheckRequest``, ``CheckResult``) are
defined with the checker in :mod:`controller.trajectory_schema` and re-exported here, as are the
goal statuses of :mod:`sims.goal_queue`.
"""

from __future__ import annotations

from pydantic import BaseModel

from sloshless.app.schemas.base import (  # noqa: F401
    ErrorResponse,
    FieldError,
    Joints,
    Num,
    Quat,
    Request,
    Response,
    Seconds,
    Vec3,
)
from sloshless.app.schemas.goals import (  # noqa: F401
    EstopResponse,
    GoalRequest,
    GoalResponse,
)
from sloshless.app.schemas.health import (  # noqa: F401
    BridgeHealth,
    ControllerAvailability,
    HealthResponse,
    LoopHealth,
    TrackHealth,
    ViewerHealth,
)
from sloshless.app.schemas.telemetry import (  # noqa: F401
    ArmFrame,
    BaseFrame,
    ControllerFrame,
    CupFrame,
    GoalRef,
    LoopFrame,
    ObjectFrame,
    ObjectWaterFrame,
    ObstacleFrame,
    ObstaclesResponse,
    RecordingInfo,
    RecordingList,
    TelemetryFrame,
    TrayFrame,
    WaterFrame,
)
from sloshless.app.schemas.twin import (  # noqa: F401
    WAITER_PAYLOAD,
    CupRequest,
    CupResponse,
    ObjectInfo,
    PayloadObjectRequest,
    PayloadRequest,
    PayloadResponse,
    ResetResponse,
    object_error_field,
    payload_error_field,
)
from sloshless.controller.payload import PayloadError  # noqa: F401
from sloshless.controller.trajectory_schema import CheckResult, TrajectoryCheckRequest  # noqa: F401
from sloshless.sims.goal_queue import FailReason, GoalStatus  # noqa: F401

#: Every message type, for the round-trip schema test and the docs.
MESSAGES: tuple[type[BaseModel], ...] = (
    ErrorResponse, GoalRequest, GoalResponse, EstopResponse, ResetResponse, CupRequest,
    CupResponse, PayloadRequest, PayloadResponse, HealthResponse, TelemetryFrame,
    TrajectoryCheckRequest, CheckResult, ObstaclesResponse,
)
