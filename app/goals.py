"""The goal book: every goal posted to the service and where it is in its life.

A goal is ``pending`` (queued), ``active`` (being driven to), then one of ``reached``, ``failed``
(reason ``unreachable``, ``timeout`` or ``solver``), ``canceled`` (by the operator, a preempting
goal or a reset) or ``aborted`` (e-stop or the bridge's watchdog). At most one goal is active. A
new goal preempts the active and pending ones unless it is queued.

Thread-safe: routes add and cancel goals, the control loop activates and finishes them. A
``listener`` hears of every new goal and every change of status (the goal database, the
recording); it is called with the book's lock held, so it must only queue the news.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from app.errors import ConflictError, NotFoundError
from app.schemas import TERMINAL_STATUSES, FailReason, GoalResponse, GoalStatus
from controller.interface import Goal


@dataclass
class GoalRecord:
    """One goal. Times are bridge time, s; position m (world); yaw rad."""

    id: str
    goal: Goal
    controller: str
    queue: bool
    timeout_s: float
    created_t: float
    status: GoalStatus = "pending"
    reason: FailReason | None = None
    message: str = ""
    started_t: float | None = None
    finished_t: float | None = None
    distance_m: float | None = None

    @property
    def done(self) -> bool:
        return self.status in TERMINAL_STATUSES

    @classmethod
    def from_response(cls, r: GoalResponse) -> GoalRecord:
        """A record as stored (:meth:`to_response`)."""
        return cls(id=r.id, goal=Goal(position=(r.position[0], r.position[1], r.position[2]),
                                      yaw=r.yaw),
                   controller=r.controller, queue=r.queue, timeout_s=r.timeout_s,
                   created_t=r.created_t, status=r.status, reason=r.reason, message=r.message,
                   started_t=r.started_t, finished_t=r.finished_t, distance_m=r.distance_m)

    def to_response(self) -> GoalResponse:
        return GoalResponse(
            id=self.id, status=self.status, reason=self.reason, message=self.message,
            position=list(self.goal.position), yaw=self.goal.yaw, controller=self.controller,
            queue=self.queue, timeout_s=self.timeout_s, created_t=self.created_t,
            started_t=self.started_t, finished_t=self.finished_t, distance_m=self.distance_m,
        )


Listener = Callable[[GoalResponse], None]


class GoalBook:
    """All goals, newest last; keeps the last ``history`` finished ones.

    Args:
        history: finished goals kept.
        listener: told of every new goal and change of status (with the lock held).
        earlier: goals of earlier service runs (finished), oldest first; new ids continue after
            the highest of their numbers, ``first_id`` at least.
        first_id: the number of the first new goal id ``g<N>``.
    """

    def __init__(self, history: int = 200, listener: Listener | None = None,
                 earlier: list[GoalResponse] = (), first_id: int = 1) -> None:
        self._lock = threading.Lock()
        self._goals: OrderedDict[str, GoalRecord] = OrderedDict()
        self._history = history
        self._listener = listener
        for r in earlier:
            self._goals[r.id] = GoalRecord.from_response(r)
            if r.id[:1] == "g" and r.id[1:].isdigit():
                first_id = max(first_id, int(r.id[1:]) + 1)
        self._ids = itertools.count(first_id)
        self._trim()

    def _changed(self, rec: GoalRecord) -> None:
        if self._listener is not None:
            self._listener(rec.to_response())

    # ----------------------------------------------------------------- routes
    def add(self, goal: Goal, controller: str, queue: bool, timeout_s: float,
            t: float) -> tuple[GoalRecord, list[str]]:
        """Add a pending goal; unless ``queue``, cancel the active and pending ones.

        Returns:
            The new record and the ids of the goals it preempted.
        """
        with self._lock:
            rec = GoalRecord(f"g{next(self._ids)}", goal, controller, queue, timeout_s, t)
            preempted = []
            if not queue:
                for other in self._goals.values():
                    if not other.done:
                        self._finish(other, "canceled", None, f"preempted by {rec.id}", t)
                        preempted.append(other.id)
            self._goals[rec.id] = rec
            self._changed(rec)
            self._trim()
            return rec, preempted

    def cancel(self, goal_id: str, t: float) -> GoalRecord:
        """Cancel a pending or active goal.

        Raises:
            NotFoundError: no such goal.
            ConflictError: it has already finished.
        """
        with self._lock:
            rec = self._get(goal_id)
            if rec.done:
                raise ConflictError(f"goal {goal_id} is already {rec.status}", field="id")
            self._finish(rec, "canceled", None, "canceled by the operator", t)
            return rec

    def get(self, goal_id: str) -> GoalRecord:
        with self._lock:
            return self._get(goal_id)

    def list(self) -> list[GoalRecord]:
        with self._lock:
            return list(self._goals.values())

    def end_all(self, status: GoalStatus, message: str, t: float) -> list[str]:
        """Finish every unfinished goal with ``status`` (aborted, canceled); their ids."""
        with self._lock:
            ids = []
            for rec in self._goals.values():
                if not rec.done:
                    self._finish(rec, status, None, message, t)
                    ids.append(rec.id)
            return ids

    def latest(self) -> GoalRecord | None:
        """The most recently posted goal, or None."""
        with self._lock:
            return next(reversed(self._goals.values()), None)

    def has_unfinished(self) -> bool:
        with self._lock:
            return any(not r.done for r in self._goals.values())

    # ----------------------------------------------------------------- control loop
    def active(self) -> GoalRecord | None:
        """The active goal, or None."""
        with self._lock:
            return next((r for r in self._goals.values() if r.status == "active"), None)

    def activate_next(self, t: float) -> GoalRecord | None:
        """Make the oldest pending goal active, if none is; the newly active one or None."""
        with self._lock:
            if any(r.status == "active" for r in self._goals.values()):
                return None
            rec = next((r for r in self._goals.values() if r.status == "pending"), None)
            if rec is not None:
                rec.status = "active"
                rec.started_t = t
                self._changed(rec)
            return rec

    def finish(self, goal_id: str, status: GoalStatus, reason: FailReason | None, message: str,
               t: float) -> bool:
        """End a goal if it is still unfinished; whether it was."""
        with self._lock:
            rec = self._goals.get(goal_id)
            if rec is None or rec.done:
                return False
            self._finish(rec, status, reason, message, t)
            return True

    def set_distance(self, goal_id: str, distance_m: float) -> None:
        with self._lock:
            rec = self._goals.get(goal_id)
            if rec is not None:
                rec.distance_m = distance_m

    # ----------------------------------------------------------------- internals
    def _get(self, goal_id: str) -> GoalRecord:
        rec = self._goals.get(goal_id)
        if rec is None:
            raise NotFoundError(f"no goal with id {goal_id!r}", field="id")
        return rec

    def _finish(self, rec: GoalRecord, status: GoalStatus, reason: FailReason | None,
                message: str, t: float) -> None:
        rec.status, rec.reason, rec.message, rec.finished_t = status, reason, message, t
        self._changed(rec)

    def _trim(self) -> None:
        finished = [k for k, r in self._goals.items() if r.done]
        for k in finished[: max(0, len(finished) - self._history)]:
            del self._goals[k]
