"""``GET /api/state``: the latest telemetry frame (the WebSocket's schema)."""

from __future__ import annotations

from fastapi import APIRouter

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.errors import UnavailableError
from sloshless.app.schemas import TelemetryFrame

router = APIRouter(tags=["telemetry"], dependencies=[AuthDep])


@router.get("/state", response_model=TelemetryFrame, responses=errors(401, 503))
def state(runtime: RuntimeDep) -> TelemetryFrame:
    """The latest telemetry frame, as the WebSocket sends it (503 before the first)."""
    frame = runtime.latest_frame()
    if frame is None:
        raise UnavailableError("no telemetry yet")
    return frame
