"""The service's goal book: the closed loop's goal queue (:class:`sims.goal_queue.GoalQueue`) with
the API's records and errors.

Routes add and cancel goals from their threads; the control loop's
:class:`sims.closed_loop.ClosedLoop` activates and finishes them. The ``listener`` (the goal
database, the recording) hears of every new goal and change of status as a
:class:`app.schemas.GoalResponse`, with the book's lock held, so it must only queue the news.
"""

from __future__ import annotations

from collections.abc import Callable

from sloshless.app.errors import ConflictError, NotFoundError
from sloshless.app.schemas import GoalResponse
from sloshless.controller.interface import Goal
from sloshless.sims.goal_queue import GoalFinishedError, GoalQueue, GoalRecord, UnknownGoalError

Listener = Callable[[GoalResponse], None]


def goal_response(rec: GoalRecord) -> GoalResponse:
    """The API's view of a goal."""
    return GoalResponse(
        id=rec.id, status=rec.status, reason=rec.reason, message=rec.message,
        position=list(rec.goal.position), yaw=rec.goal.yaw, controller=rec.controller,
        queue=rec.queue, timeout_s=rec.timeout_s, created_t=rec.created_t,
        started_t=rec.started_t, finished_t=rec.finished_t, distance_m=rec.distance_m,
    )


def goal_record(r: GoalResponse) -> GoalRecord:
    """A goal as stored (:func:`goal_response`)."""
    return GoalRecord(id=r.id, goal=Goal(position=(r.position[0], r.position[1], r.position[2]),
                                         yaw=r.yaw),
                      controller=r.controller, queue=r.queue, timeout_s=r.timeout_s,
                      created_t=r.created_t, status=r.status, reason=r.reason,
                      message=r.message, started_t=r.started_t, finished_t=r.finished_t,
                      distance_m=r.distance_m)


class GoalBook(GoalQueue):
    """All goals posted to the service, newest last; keeps the last ``history`` finished ones.

    Args:
        history: finished goals kept.
        listener: told of every new goal and change of status (with the lock held).
        earlier: goals of earlier service runs (finished), oldest first; new ids continue after
            the highest of their numbers, ``first_id`` at least.
        first_id: the number of the first new goal id ``g<N>``.
    """

    def __init__(self, history: int = 200, listener: Listener | None = None,
                 earlier: list[GoalResponse] = (), first_id: int = 1) -> None:
        super().__init__(history, None if listener is None else
                         (lambda rec: listener(goal_response(rec))),
                         [goal_record(r) for r in earlier], first_id)

    def cancel(self, goal_id: str, t: float) -> GoalRecord:
        """Cancel a pending or active goal.

        Raises:
            NotFoundError: no such goal.
            ConflictError: it has already finished.
        """
        try:
            return super().cancel(goal_id, t)
        except UnknownGoalError as exc:
            raise NotFoundError(str(exc), field="id") from None
        except GoalFinishedError as exc:
            raise ConflictError(str(exc), field="id") from None

    def get(self, goal_id: str) -> GoalRecord:
        """The goal ``goal_id``.

        Raises:
            NotFoundError: no such goal.
        """
        try:
            return super().get(goal_id)
        except UnknownGoalError as exc:
            raise NotFoundError(str(exc), field="id") from None
