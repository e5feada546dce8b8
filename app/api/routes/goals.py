"""Goals: post (preempting unless queued), list, get, cancel."""

from __future__ import annotations

from fastapi import APIRouter, status

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.goals import goal_response
from sloshless.app.schemas import GoalRequest, GoalResponse

router = APIRouter(prefix="/goals", tags=["goals"], dependencies=[AuthDep])


@router.post("", response_model=GoalResponse, status_code=status.HTTP_201_CREATED,
             responses=errors(400, 401, 409, 413, 422, 503))
def post_goal(body: GoalRequest, runtime: RuntimeDep) -> GoalResponse:
    """Send the tray to ``position`` (world, m) with heading ``yaw`` (rad), level.

    Preempts the active and pending goals unless ``queue`` is true. Refused at submission with a
    422 naming the field (``position.<i>`` or ``position``) when no controller can reach it:
    outside the arena, below the floor (the tray's underside would be), inside the robot's base
    where it stands now, above the arm's reach; also for an unknown controller. 409 during an
    e-stop.
    """
    return goal_response(runtime.submit_goal(body))


@router.get("", response_model=list[GoalResponse], responses=errors(401))
def list_goals(runtime: RuntimeDep) -> list[GoalResponse]:
    """Every goal still remembered, oldest first."""
    return [goal_response(g) for g in runtime.goals.list()]


@router.get("/{goal_id}", response_model=GoalResponse, responses=errors(401, 404))
def get_goal(goal_id: str, runtime: RuntimeDep) -> GoalResponse:
    """One goal and its progress (finished goals too, while the history keeps them)."""
    return goal_response(runtime.goals.get(goal_id))


@router.delete("/{goal_id}", response_model=GoalResponse, responses=errors(401, 404, 409),
               summary="Cancel a goal (the record is kept)")
def cancel_goal(goal_id: str, runtime: RuntimeDep) -> GoalResponse:
    """Cancel a pending or active goal: the robot holds still where it is, and the goal ends
    with status ``canceled``.

    **Cancel-and-keep:** DELETE ends the goal, it does not erase it. The record stays in the
    goal history, so ``GET /api/goals/{goal_id}`` keeps answering 200 with status ``canceled``
    (the history keeps the newest ``goals.history`` finished goals). A second DELETE of the same
    goal is a 409 (it has already ended), as is a DELETE of a goal that was reached, failed or
    aborted.
    """
    return goal_response(runtime.cancel_goal(goal_id))
