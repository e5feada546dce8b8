"""The NMPC tick in two phases (``solver.rti_phases: split``, controller.nmpc.prepared_tick): the
preparation after the command, the feedback at the next measurement.

Where the measurement is what the plan predicted, the split tick commands exactly what the joint
tick does; on the plant it carries the cup to the goal as the joint tick does; anything the
prepared QP was made from that changes (an obstacle appears, the goal changes) sends the tick
back to the joint path for that tick."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.nmpc import NmpcController
from sloshless.controller.obstacles import Obstacle

from .plant import KinematicPlant, run

TAU = 0.01


def _config(phases: str) -> dict:
    return {"solver": {"time_budget_ms": None, "rti_phases": phases}}


@pytest.fixture(scope="module")
def joint(robot, cup):
    return NmpcController(robot, cup, _config("joint"))


@pytest.fixture(scope="module")
def split(robot, cup):
    return NmpcController(robot, cup, _config("split"))


def _start(ctrls, robot, home_q, dx=0.6) -> tuple[RobotState, Goal]:
    state = RobotState(0.0, np.zeros(3), np.zeros(2), np.array(home_q), np.zeros(len(home_q)))
    p, _ = robot.frame_pose(state.base_pose, state.q)
    goal = Goal((p[0] + dx, p[1] + 0.1, p[2]), 0.0)
    for c in ctrls:
        c.reset()
        c.set_goal(goal, state)
    return state, goal


def _as_predicted(ctrl: NmpcController, t: float) -> RobotState:
    """The state the controller's last tick predicted for the next one, as measured."""
    x = ctrl._predicted_next()
    L = ctrl.layout
    nu = x[L.nu]
    return RobotState(t, x[L.pose].copy(), nu[:L.n_base].copy(), x[L.arm].copy(),
                      nu[L.n_base:].copy())


def test_a_prepared_tick_commands_exactly_the_joint_tick_where_the_prediction_was_exact(
        joint, split, robot, home_q):
    state, _ = _start((joint, split), robot, home_q)
    prepared = []
    for k in range(60):
        cj, cs = joint.step(state), split.step(state)
        assert joint.info.status == split.info.status == "ok"
        assert (cj.v, cj.omega) == (cs.v, cs.omega) and np.array_equal(cj.dq, cs.dq), k
        assert not joint.info.prepared
        prepared.append(split.info.prepared)
        joint.prepare()  # a no-op for the joint tick
        split.prepare()
        state = _as_predicted(joint, state.t + TAU)  # its clock too: t + tau, as predicted
    assert prepared[0] is False and all(prepared[1:]), prepared
    # the tick is the feedback alone; the preparation ran before it
    assert split.info.ahead_ms > 0.0 and joint.info.ahead_ms == 0.0


@pytest.mark.slow
def test_the_split_tick_carries_the_cup_to_the_goal_on_the_plant(split, robot, cup, model,
                                                                  home_q):
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    _, goal = _start((split,), robot, home_q)
    infos = run(split, plant, 5.0)
    p, _ = plant.tray()
    assert np.linalg.norm(p - np.array(goal.position)) < 0.01
    assert all(i.status == "ok" for i in infos)
    assert np.array(plant.margins).min() > 0.0  # no lift, slip or tip
    assert plant.water.min_spill_margin > split.config.margins.spill_margin_min
    share = np.mean([i.prepared for i in infos])
    assert share > 0.95, share  # (the plant's held velocities differ from the model's ramps)


def test_an_obstacle_that_appears_sends_that_tick_back_to_the_joint_path(split, robot, home_q):
    state, _ = _start((split,), robot, home_q)
    ball = Obstacle(name="ball", shape="sphere", radius=0.11, position=(3.0, 3.0, 0.6))
    seen = []
    for k in range(12):
        if k == 6:
            split.set_obstacles((ball,))
        split.step(state)
        seen.append(split.info.prepared)
        split.prepare()
        state = _as_predicted(split, state.t + TAU)
    assert seen == [False, True, True, True, True, True, False, True, True, True, True, True]


def test_a_tick_off_its_prepared_time_or_after_a_new_goal_is_a_joint_one(split, robot, home_q):
    state, goal = _start((split,), robot, home_q)
    split.step(state)
    split.prepare()
    late = _as_predicted(split, 3 * TAU)  # two ticks missed
    split.step(late)
    assert not split.info.prepared and split.info.status == "ok"
    split.prepare()
    split.set_goal(Goal(goal.position, 0.3), late)
    split.step(_as_predicted(split, 4 * TAU))
    assert not split.info.prepared and split.info.status == "ok"
