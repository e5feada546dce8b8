"""A goal's path is planned beside the loop (``settings.goal_planning``): with ``process`` the
NMPC's guidance is made in the plan worker while the goal waits pending, and telemetry says so;
the loop's process never plans it, and the goal starts with the plan its own planner would have
made. With ``loop`` it is planned on the loop's thread as the goal starts (the runner's way)."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.app.controllers import ControllerPool
from sloshless.app.runtime import Runtime
from sloshless.app.schemas import GoalRequest
from sloshless.app.settings import Settings
from sloshless.controller.nmpc import guidance
from tests.app.fakes import FakeBridge
from tests.app.helpers import wait_for

#: A goal the base drives to and turns for (the arm's turn of the tray is searched).
GOAL = [1.6, 0.4, 0.75]
YAW = 0.6


@pytest.mark.parametrize("where", ["process", "loop"])
def test_a_goal_is_planned_where_the_settings_say_and_starts_with_that_plan(
        monkeypatch: pytest.MonkeyPatch, where: str) -> None:
    planned_here: list[guidance.PlanInputs] = []
    plan_here = guidance.GoalPlanner.plan

    def counting(self, inputs):
        planned_here.append(inputs)
        return plan_here(self, inputs)

    monkeypatch.setattr(guidance.GoalPlanner, "plan", counting)
    asked: list[guidance.PlanInputs] = []
    pool_plan = ControllerPool.plan

    def recording(self, name, controller, inputs):
        future = pool_plan(self, name, controller, inputs)
        if future is not None:  # (None: not planned beside the loop)
            asked.append(inputs)
        return future

    monkeypatch.setattr(ControllerPool, "plan", recording)
    rt = Runtime(Settings(viewer=False, goal_planning=where), FakeBridge())
    rt.start(warm_controller=False)
    try:
        if rt.controllers.planner is not None:
            rt.controllers.planner.start()  # (spawned while the NMPC is built, as serve does)
        ctrl = rt.controllers.get("nmpc")  # the default cup's NMPC (in the code cache)
        frames = []
        rt.subscribe_telemetry(lambda packet: frames.append(packet.frame))
        rec = rt.submit_goal(GoalRequest(position=GOAL, yaw=YAW))
        wait_for(lambda: rt.goals.get(rec.id).status != "pending", timeout=60.0)
        assert rt.goals.get(rec.id).status == "active"
        waited = [f.controller for f in frames if f.controller.preparing]
        if where == "loop":
            assert planned_here and not asked and not waited
            return
        assert planned_here == [] and len(asked) >= 1  # planned in the worker, not here
        assert waited and all(c.preparing == "nmpc" and c.preparing_step == "plan"
                              for c in waited)
        assert [c.preparing_s for c in waited] == sorted(c.preparing_s for c in waited)
        started = ctrl._guidance
        here = plan_here(ctrl.planner, asked[-1])  # the same inputs, planned here
        assert started.plan._robot is ctrl.robot  # refers to the loop's own model
        assert np.array_equal(started.placement, here.placement)
        assert (started.arm_yaw, started.direct) == (here.arm_yaw, here.direct) != (0.0, True)
        taus = np.linspace(0.0, here.duration, 40)
        assert np.array_equal(started.path.sample_many(taus), here.path.sample_many(taus))
    finally:
        rt.stop()
