"""All REST routes under ``/api``."""

from fastapi import APIRouter

from sloshless.app.api.routes import (
    estop,
    goals,
    health,
    obstacles,
    recordings,
    robot,
    state,
    trajectories,
    twin,
)

api_router = APIRouter(prefix="/api")
for module in (health, robot, state, goals, estop, twin, obstacles, trajectories,
               recordings):
    api_router.include_router(module.router)
