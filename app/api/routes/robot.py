"""``GET /api/robot``: the robot the service drives (name, base kind and limits, the arm's joints
with their limits, the tray), from its robot description file."""

from __future__ import annotations

from functools import lru_cache

from fastapi import APIRouter

from app.api.deps import AuthDep
from app.api.routes.common import errors
from app.errors import UnavailableError
from app.schemas.robot import RobotResponse
from controller.robot_description import RobotFileError, default_robot_description

router = APIRouter(tags=["robot"], dependencies=[AuthDep])


@lru_cache(maxsize=1)
def _described() -> RobotResponse:
    return RobotResponse.of(default_robot_description())


@router.get("/robot", response_model=RobotResponse, responses=errors(401, 503))
def robot() -> RobotResponse:
    """The loaded robot: its name, base kind and limits, the arm's joints root to tip with
    their limits and home, the mount, the tray and its pose at home (503 when its description
    file cannot be read). For now the default robot,
    ``controller/data/robots/jackal-j2n6s300.yaml``, the one the service drives."""
    try:
        return _described()
    except RobotFileError as exc:
        raise UnavailableError(f"the robot description: {exc}") from None
