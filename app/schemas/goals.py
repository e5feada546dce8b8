"""Goals and the e-stop: what ``/api/goals`` and ``/api/estop`` take and answer."""

from __future__ import annotations

from pydantic import Field

from sloshless.app.schemas.base import (
    Num,
    Request,
    Response,
    Seconds,
    Vec3,
)
from sloshless.sims.goal_queue import FailReason, GoalStatus


class GoalRequest(Request):
    """``POST /api/goals``: where the tray frame origin should go, level, with a heading."""

    position: Vec3 = Field(description="tray frame origin in the world, m")
    yaw: Num = Field(0.0, description="tray heading about world z, rad")
    controller: str | None = Field(None, description="nmpc, baseline, rl, rl-water or "
                                   "rl-wholebody (GET "
                                   "/api/health lists them); default: the service's")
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


