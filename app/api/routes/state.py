"""``GET /api/state``: the latest telemetry frame (the WebSocket's schema)."""

from __future__ import annotations

from fastapi import APIRouter, Response

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.errors import UnavailableError
from sloshless.app.schemas import TelemetryFrame

router = APIRouter(tags=["telemetry"], dependencies=[AuthDep])


@router.get("/state", response_model=TelemetryFrame, responses=errors(401, 503))
async def state(runtime: RuntimeDep) -> Response:
    """The latest telemetry frame, as the WebSocket sends it: the same JSON text, encoded once
    per frame by the loop (503 before the first)."""
    packet = runtime.latest_packet()
    if packet is None:
        raise UnavailableError("no telemetry yet")
    return Response(packet.text, media_type="application/json")
