"""E-stop: brake safely, then hold; abort every goal. Release lets goals be posted again."""

from __future__ import annotations

from fastapi import APIRouter

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.schemas import EstopResponse

router = APIRouter(prefix="/estop", tags=["estop"], dependencies=[AuthDep])


@router.post("", response_model=EstopResponse, responses=errors(401))
def estop(runtime: RuntimeDep) -> EstopResponse:
    """Engage the e-stop: brake to rest and hold there, aborting every goal."""
    return runtime.estop()


@router.post("/release", response_model=EstopResponse, responses=errors(401, 409))
def release(runtime: RuntimeDep) -> EstopResponse:
    """Release once the robot is at rest (waits for the braking ramp, up to 3 s; 409 if it is
    still braking then)."""
    return runtime.release_estop()
