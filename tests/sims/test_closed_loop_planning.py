"""Goals planned beside the loop: a source that plans (``ControllerSource.plan``) keeps the goal
pending while its plan is made, starts it with that plan, plans it again when the robot moved
meanwhile, and fails it when planning fails; a source that does not (the runner's) plans it as
it starts, on the loop's thread."""

from __future__ import annotations

from concurrent.futures import Future

import numpy as np
import pytest

from sloshless.controller.interface import Command, ControllerInfo, Goal, RobotState
from sloshless.controller.kinematics import default_model
from sloshless.controller.kinova_j2n6s300 import HOME_Q
from sloshless.controller.nmpc.guidance import PLAN_FIT_M, PlanInputs
from sloshless.sims.closed_loop import PLAN_WAIT_S, ClosedLoop, OneController
from sloshless.sims.goal_queue import GoalQueue
from sloshless.sims.loop import Scene

GOAL = Goal(position=(1.5, 0.2, 0.8), yaw=0.0)


class PlannedController:
    """Plans its goals from :class:`PlanInputs` (what the NMPC does with its guidance); records
    each ``set_goal`` and each plan made here, on the caller's thread."""

    name = "planned"

    def __init__(self) -> None:
        self.set_goals: list[tuple[Goal | None, object]] = []
        self.planned_here = 0
        self.planner = self  # (what a source would send to be planned elsewhere)
        self.info = ControllerInfo()

    def plan_inputs(self, goal: Goal, state: RobotState) -> PlanInputs:
        return PlanInputs(goal, np.asarray(state.base_pose, float), np.zeros(3),
                          np.asarray(state.q, float), float(state.base_twist[0]))

    def plan(self, inputs: PlanInputs) -> tuple[str, tuple[float, ...]]:
        return ("plan from", tuple(inputs.base_pose))

    def set_goal(self, goal: Goal | None, state: RobotState, plan: object = None) -> None:
        if goal is not None and plan is None:
            self.planned_here += 1
            plan = self.plan(self.plan_inputs(goal, state))
        self.set_goals.append((goal, plan))

    def step(self, state: RobotState) -> Command:
        self.info = ControllerInfo(status="ok")
        return Command.zero()


class PlanningSource(OneController):
    """The controller, and its plans as futures the test completes (or fails)."""

    def __init__(self, controller: PlannedController) -> None:
        super().__init__("planned", controller)
        self.requests: list[tuple[PlanInputs, Future]] = []

    def plan(self, name: str, controller: PlannedController, inputs: PlanInputs) -> Future:
        assert name == "planned" and controller is self.controller
        future: Future = Future()
        self.requests.append((inputs, future))
        return future


@pytest.fixture(scope="module")
def robot():
    return default_model()


def _state(t: float, x: float = 0.0) -> RobotState:
    return RobotState(t=t, base_pose=np.array([x, 0.0, 0.0]), base_twist=np.zeros(2),
                      q=np.array(HOME_Q), dq=np.zeros(6))


def _loop(robot, source) -> tuple[ClosedLoop, GoalQueue]:
    goals = GoalQueue()
    return ClosedLoop(robot, Scene.of(), source, goals), goals


def test_a_goal_waits_pending_while_it_is_planned_then_starts_with_that_plan(robot) -> None:
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    for k in range(5):
        loop.tick(_state(0.01 * k))
        assert goals.get(rec.id).status == "pending" and loop.controller is None
        assert loop.preparing is not None and loop.preparing.step == "plan"
        assert loop.preparing.controller == "planned" and loop.preparing.since_t == 0.0
        assert loop.waiting_for == "planned" and loop.source == "zero"
    assert len(source.requests) == 1 and ctrl.set_goals == []  # asked once, nothing started
    inputs, future = source.requests[0]
    assert inputs.goal == GOAL and tuple(inputs.base_pose) == (0.0, 0.0, 0.0)
    future.set_result("the plan")
    loop.tick(_state(0.05))
    assert goals.get(rec.id).status == "active" and loop.active_id == rec.id
    assert ctrl.set_goals == [(GOAL, "the plan")] and ctrl.planned_here == 0
    assert loop.preparing is None and loop.waiting_for is None
    assert loop.source == "planned"


def test_a_robot_that_moved_while_the_goal_was_planned_has_it_planned_again(robot) -> None:
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    loop.tick(_state(0.0))
    source.requests[0][1].set_result("a stale plan")
    moved = 3 * PLAN_FIT_M
    loop.tick(_state(0.01, x=moved))
    assert goals.get(rec.id).status == "pending" and len(source.requests) == 2
    assert source.requests[1][0].base_pose[0] == moved  # from where the robot is now
    source.requests[1][1].set_result("the plan from here")
    loop.tick(_state(0.02, x=moved + PLAN_FIT_M / 2))  # within the fit: it starts with it
    assert goals.get(rec.id).status == "active"
    assert ctrl.set_goals == [(GOAL, "the plan from here")]


def test_a_goal_whose_planning_fails_fails_as_it_would_have_started(robot) -> None:
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    loop.tick(_state(0.0))
    source.requests[0][1].set_exception(ValueError("no placement reaches the goal"))
    loop.tick(_state(0.01))
    got = goals.get(rec.id)
    assert got.status == "failed" and got.reason == "unreachable"
    assert "no placement" in got.message and ctrl.set_goals == []


def test_the_next_goal_waits_for_its_plan_too_and_the_preparing_says_since_when(robot) -> None:
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    first, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    second, _ = goals.add(Goal((0.0, 0.0, 0.8)), "planned", True, 30.0, 0.0)
    loop.tick(_state(0.0))
    source.requests[0][1].set_result("first plan")
    loop.tick(_state(0.01))
    assert goals.get(first.id).status == "active" and loop.preparing is None
    goals.cancel(first.id, 0.5)
    loop.tick(_state(0.5))
    assert goals.get(second.id).status == "pending"
    assert loop.preparing.step == "plan" and loop.preparing.since_t == 0.5
    assert source.requests[1][0].goal == second.goal
    source.requests[1][1].set_result("second plan")
    loop.tick(_state(0.51))
    assert goals.get(second.id).status == "active" and ctrl.set_goals[-1] == (second.goal,
                                                                              "second plan")


def test_a_source_that_does_not_plan_has_the_goal_planned_as_it_starts(robot) -> None:
    """The headless runner's source: the goal starts on the tick it becomes next, planned on
    the loop's thread (so the runner's results are those of before planning moved out)."""
    ctrl = PlannedController()
    loop, goals = _loop(robot, OneController("planned", ctrl))
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    loop.tick(_state(0.0))
    assert goals.get(rec.id).status == "active" and ctrl.planned_here == 1
    assert ctrl.set_goals == [(GOAL, ("plan from", (0.0, 0.0, 0.0)))]


def test_a_plan_fits_a_robot_within_the_tolerances_and_obstacles_that_barely_moved() -> None:
    from sloshless.controller.obstacles import Obstacle

    pillar = Obstacle(name="pillar", shape="cylinder", radius=0.2, height=2.0,
                      position=(1.0, 0.1, 0.0))
    base = PlanInputs(GOAL, np.zeros(3), np.zeros(3), np.array(HOME_Q), 0.0, (pillar,))

    def moved(**kw) -> PlanInputs:
        fields = {"goal": GOAL, "base_pose": np.zeros(3), "p_world_tray": np.zeros(3),
                  "q": np.array(HOME_Q), "base_speed": 0.0, "obstacles": (pillar,), **kw}
        return PlanInputs(**fields)

    def at(x: float, **kw) -> Obstacle:
        return pillar.model_copy(update={"position": (x, 0.1, 0.0), **kw})

    assert base.close_to(moved(base_pose=np.array([PLAN_FIT_M / 2, 0.0, 0.002])))
    assert base.close_to(moved(obstacles=(at(1.005),)))  # a motion-capture track's jitter
    # an observation stamps a static obstacle with its time (Obstacle.observed): still the same
    assert base.close_to(moved(obstacles=(pillar.observed(12.5),)))
    assert base.close_to(moved(obstacles=(at(1.0, launch_t=3.0),)))
    assert not base.close_to(moved(base_pose=np.array([2 * PLAN_FIT_M, 0.0, 0.0])))
    assert not base.close_to(moved(base_pose=np.array([0.0, 0.0, 0.01])))
    assert not base.close_to(moved(base_speed=0.05))
    assert not base.close_to(moved(q=np.array(HOME_Q) + 0.01))
    assert not base.close_to(moved(goal=Goal((1.5, 0.2, 0.8), 0.1)))
    assert not base.close_to(moved(obstacles=(at(1.02),)))
    assert not base.close_to(moved(obstacles=(at(1.0, radius=0.3),)))
    assert not base.close_to(moved(obstacles=()))
    assert not base.close_to(moved(obstacles=(pillar, at(3.0, name="box"))))


def test_a_plan_that_does_not_come_is_made_as_the_goal_starts(robot) -> None:
    """The planning process hangs or starves: after PLAN_WAIT_S the goal is planned on the
    loop's thread rather than never starting."""
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    loop.tick(_state(0.0))
    loop.tick(_state(PLAN_WAIT_S - 0.01))
    assert goals.get(rec.id).status == "pending" and len(source.requests) == 1
    loop.tick(_state(PLAN_WAIT_S))
    assert goals.get(rec.id).status == "active" and ctrl.planned_here == 1
    assert source.requests[0][1].cancelled() and len(source.requests) == 1


def test_a_goal_whose_plans_never_fit_is_planned_as_it_starts(robot) -> None:
    """Each plan comes back from a robot that has moved on since it was asked for (here: a
    drift of more than the fit per plan): after PLAN_WAIT_S from the first ask the goal is
    planned on the loop's thread rather than waiting pending for ever."""
    ctrl = PlannedController()
    source = PlanningSource(ctrl)
    loop, goals = _loop(robot, source)
    rec, _ = goals.add(GOAL, "planned", False, 30.0, 0.0)
    t, x = 0.0, 0.0
    while t < PLAN_WAIT_S - 0.1:
        loop.tick(_state(t, x=x))
        assert goals.get(rec.id).status == "pending"
        source.requests[-1][1].set_result("a stale plan")
        t, x = t + 0.1, x + 3 * PLAN_FIT_M
    assert len(source.requests) > 10  # asked again and again, from where the robot then was
    loop.tick(_state(PLAN_WAIT_S + 0.01, x=x))
    assert goals.get(rec.id).status == "active" and ctrl.planned_here == 1
