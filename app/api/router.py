"""All REST routes under ``/api``."""

from fastapi import APIRouter

from app.api.routes import estop, goals, health, recordings, state, trajectories, twin

api_router = APIRouter(prefix="/api")
for module in (health, state, goals, estop, twin, trajectories, recordings):
    api_router.include_router(module.router)
