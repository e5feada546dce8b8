"""``GET /api/health``: liveness, and whether the control loop runs on time."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from sloshless.app.api.deps import RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.schemas import HealthResponse

router = APIRouter(tags=["health"])


@router.get("/health", response_model=HealthResponse, responses=errors(503))
def health(runtime: RuntimeDep) -> HealthResponse | JSONResponse:
    """200 while the control loop runs (``status`` says ``degraded`` when it is late or the
    bridge is not ok); 503 when the loop has stopped."""
    h = runtime.health()
    if not h.loop.running:
        return JSONResponse(h.model_dump(), status_code=503)
    return h
