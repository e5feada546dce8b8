"""Obstacles: ``GET`` / ``POST /api/obstacles``, ``PUT`` / ``DELETE /api/obstacles/{name}``.

Bodies are :class:`controller.obstacles.Obstacle` (validated like a scenario's ``obstacles:``;
a bad one is a 422 naming the obstacle and the field, and changes nothing). Applied to the twin
(sim bridge) and to the controllers, which see every obstacle as a tracker would each tick.
Obstacles tracked by motion capture (``rosbridge.mocap``) come from their poses, the same way;
the REST cannot change them. A
request's ``launch_t`` counts from when it arrives (0: the motion starts at once); responses give
it in bridge time. ``POST /api/reset`` restarts that clock: an obstacle added here goes on from
where it is, its motion re-based on the new clock (``Runtime._obstacles_after_reset``).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.schemas import ObstaclesResponse
from sloshless.controller.obstacles import Obstacle

router = APIRouter(tags=["obstacles"], dependencies=[AuthDep])

Name = Annotated[str, Path(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.\-]+$")]

EXAMPLES = {
    "pillar": {"summary": "a pillar on the floor",
               "value": {"name": "pillar", "shape": "cylinder", "radius": 0.15, "height": 2.0,
                         "position": [1.2, 0.0, 0.0]}},
    "walker": {"summary": "a person walking across at 0.6 m/s",
               "value": {"name": "walker", "shape": "cylinder", "radius": 0.25, "height": 1.8,
                         "position": [2.5, 2.0, 0.0], "velocity": [0.0, -0.6, 0.0]}},
    "ball": {"summary": "a ball thrown in 1 s (upright's v0)",
             "value": {"name": "ball", "shape": "sphere", "radius": 0.11,
                       "position": [1.0, -2.0, 0.6], "velocity": [0.0, 2.67, 3.68],
                       "ballistic": True, "launch_t": 1.0}},
}


@router.get("/obstacles", response_model=ObstaclesResponse, responses=errors(401))
def list_obstacles(runtime: RuntimeDep) -> ObstaclesResponse:
    """The obstacles now."""
    return runtime.obstacles_response()


@router.post("/obstacles", response_model=ObstaclesResponse, status_code=201,
             responses=errors(400, 401, 409, 413, 422, 503))
def add_obstacle(body: Annotated[Obstacle, Body(openapi_examples=EXAMPLES)],
                 runtime: RuntimeDep) -> ObstaclesResponse:
    """Add an obstacle (422: a name in use, more than 16, the robot inside it, a bad field; 409:
    the name of a motion-capture track)."""
    return runtime.add_obstacle(body)


@router.put("/obstacles/{name}", response_model=ObstaclesResponse,
            responses=errors(400, 401, 409, 413, 422, 503))
def put_obstacle(name: Name, body: Annotated[Obstacle, Body(openapi_examples=EXAMPLES)],
                 runtime: RuntimeDep) -> ObstaclesResponse:
    """Replace (move, reshape, throw) the obstacle ``name``, or add it (409: a motion-capture
    track: its poses place it)."""
    return runtime.put_obstacle(name, body)


@router.delete("/obstacles/{name}", response_model=ObstaclesResponse,
               responses=errors(401, 404, 409, 422, 503))
def delete_obstacle(name: Name, runtime: RuntimeDep) -> ObstaclesResponse:
    """Remove the obstacle ``name`` (409: a motion-capture track, kept even when stale)."""
    return runtime.delete_obstacle(name)
