"""A scenario played on a closed loop: its goals queued at the start, its operator's e-stop at
``estop_at``.

The headless runner plays every scenario this way, and ``sloshless serve --play`` plays one on
the service's loop, so the two run the same ticks from the same start
(:class:`sims.closed_loop.ClosedLoop`).
"""

from __future__ import annotations

from sloshless.sims.closed_loop import ClosedLoop
from sloshless.sims.goal_queue import GoalQueue, GoalRecord
from sloshless.sims.scenario import Scenario


class ScenarioPlay:
    """The script of ``scenario`` for goals driven by ``controller`` (module docstring).

    Args:
        scenario: the scenario.
        controller: the controller of its goals (default: the scenario's).
    """

    def __init__(self, scenario: Scenario, controller: str | None = None) -> None:
        self.scenario = scenario
        self.controller = controller or scenario.controller
        self._t0: float | None = None
        self._estopped = False

    def queue_goals(self, goals: GoalQueue, t: float) -> list[GoalRecord]:
        """Queue the scenario's goals, in order, at robot time ``t`` (s): the start of the run."""
        self._t0 = float(t)
        return [goals.add(g.to_goal(), self.controller, True, g.timeout, t)[0]
                for g in self.scenario.goals]

    def before_tick(self, loop: ClosedLoop, t: float) -> bool:
        """Call before each tick at robot time ``t`` (s); whether the scenario's e-stop engaged
        now."""
        at = self.scenario.estop_at
        if at is None or self._estopped or self._t0 is None or t - self._t0 < at - 1e-9:
            return False
        self._estopped = True
        loop.estop("e-stop (scenario)")
        return True
