"""The goal queue of the closed loop: every goal given and where it is in its life.

A goal is ``pending`` (queued), ``active`` (being driven to), then one of ``reached``, ``failed``
(reason ``unreachable``, ``timeout`` or ``solver``), ``canceled`` (by the operator, a preempting
goal or a reset) or ``aborted`` (e-stop or the robot bridge). At most one goal is active. A new
goal preempts the active and pending ones unless it is queued.

:class:`sims.closed_loop.ClosedLoop` activates and finishes goals; the runner queues a scenario's
goals in it at the start, the service's routes add and cancel them from other threads (the
service's goal book, ``app.goals.GoalBook``, is this queue with the API's errors and records).
Thread-safe. A ``listener`` hears of every new goal and every change of status; it is called with
the queue's lock held, so it must only hand the news on. Times are the robot's clock, s.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Literal

from sloshless.controller.interface import Goal

GoalStatus = Literal["pending", "active", "reached", "failed", "canceled", "aborted"]
FailReason = Literal["unreachable", "timeout", "solver"]
TERMINAL_STATUSES: frozenset[str] = frozenset({"reached", "failed", "canceled", "aborted"})


class UnknownGoalError(LookupError):
    """No goal with that id."""


class GoalFinishedError(ValueError):
    """The goal has already finished."""


@dataclass
class GoalRecord:
    """One goal. Times are the robot's clock, s; position m (world); yaw rad.

    Attributes:
        id: ``g<N>``.
        goal: where the tray goes.
        controller: the controller that drives to it.
        queue: it waited for the goals before it instead of preempting them.
        timeout_s: the time it may take once active, s.
        created_t: when it was given, s.
        status: where it is in its life (module docstring).
        reason: why it failed (status ``failed``).
        message: what the loop said when it finished.
        started_t: when it became active, s.
        finished_t: when it finished, s.
        distance_m: the tray's distance to it at the last check, m.
    """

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


Listener = Callable[[GoalRecord], None]


class GoalQueue:
    """All goals, oldest first; keeps the last ``history`` finished ones.

    Args:
        history: finished goals kept.
        listener: told of every new goal and change of status (with the lock held).
        earlier: finished goals of earlier runs, oldest first; new ids continue after the highest
            of their numbers, ``first_id`` at least.
        first_id: the number of the first new goal id ``g<N>``.
    """

    def __init__(self, history: int = 200, listener: Listener | None = None,
                 earlier: Iterable[GoalRecord] = (), first_id: int = 1) -> None:
        self._lock = threading.Lock()
        self._goals: OrderedDict[str, GoalRecord] = OrderedDict()
        self._history = history
        self._listener = listener
        for rec in earlier:
            self._goals[rec.id] = rec
            if rec.id[:1] == "g" and rec.id[1:].isdigit():
                first_id = max(first_id, int(rec.id[1:]) + 1)
        self._ids = itertools.count(first_id)
        self._trim()

    def _changed(self, rec: GoalRecord) -> None:
        if self._listener is not None:
            self._listener(rec)

    # ----------------------------------------------------------------- givers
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
            UnknownGoalError: no such goal.
            GoalFinishedError: it has already finished.
        """
        with self._lock:
            rec = self._get(goal_id)
            if rec.done:
                raise GoalFinishedError(f"goal {goal_id} is already {rec.status}")
            self._finish(rec, "canceled", None, "canceled by the operator", t)
            return rec

    def get(self, goal_id: str) -> GoalRecord:
        """The goal ``goal_id``.

        Raises:
            UnknownGoalError: no such goal.
        """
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
        """The most recently given goal, or None."""
        with self._lock:
            return next(reversed(self._goals.values()), None)

    def has_unfinished(self) -> bool:
        with self._lock:
            return any(not r.done for r in self._goals.values())

    # ----------------------------------------------------------------- the loop
    def active(self) -> GoalRecord | None:
        """The active goal, or None."""
        with self._lock:
            return next((r for r in self._goals.values() if r.status == "active"), None)

    def activate_next(self, t: float, ready: Callable[[GoalRecord], bool] | None = None
                      ) -> GoalRecord | None:
        """Make the oldest pending goal active at ``t`` (s), if none is active and it is
        ``ready`` (default: always); the newly active one or None."""
        with self._lock:
            rec = self._next_pending()
            if rec is None or (ready is not None and not ready(rec)):
                return None
            rec.status = "active"
            rec.started_t = t
            self._changed(rec)
            return rec

    def next_pending(self) -> GoalRecord | None:
        """The goal :meth:`activate_next` would activate (None while one is active)."""
        with self._lock:
            return self._next_pending()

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
    def _next_pending(self) -> GoalRecord | None:
        if any(r.status == "active" for r in self._goals.values()):
            return None
        return next((r for r in self._goals.values() if r.status == "pending"), None)

    def _get(self, goal_id: str) -> GoalRecord:
        rec = self._goals.get(goal_id)
        if rec is None:
            raise UnknownGoalError(f"no goal with id {goal_id!r}")
        return rec

    def _finish(self, rec: GoalRecord, status: GoalStatus, reason: FailReason | None,
                message: str, t: float) -> None:
        rec.status, rec.reason, rec.message, rec.finished_t = status, reason, message, t
        self._changed(rec)

    def _trim(self) -> None:
        finished = [k for k, r in self._goals.items() if r.done]
        for k in finished[: max(0, len(finished) - self._history)]:
            del self._goals[k]
