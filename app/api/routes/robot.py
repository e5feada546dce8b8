"""``GET /api/robot``: the robot the service drives (name, base kind and limits, the arm's joints
with their limits, the tray), from its robot description file (``settings.robot``, ``serve
--robot FILE``; default the Jackal with the Jaco2 j2n6s300)."""

from __future__ import annotations

from fastapi import APIRouter

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.schemas.robot import RobotResponse

router = APIRouter(tags=["robot"], dependencies=[AuthDep])


@router.get("/robot", response_model=RobotResponse, responses=errors(401, 503))
def robot(runtime: RuntimeDep) -> RobotResponse:
    """The loaded robot: its name, base kind and limits, the arm's joints root to tip with
    their limits and home, the mount, the tray and its pose at home."""
    return RobotResponse.of(runtime.robot.description)
