"""A fixed base's level reach (controller/level_reach.py) and the NMPC's use of it: a goal the
arm can carry the tray to level is planned with the posture there as its reference; one that
needs the wrist the other way round is refused, saying why."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sloshless.controller.angles import yaw_of
from sloshless.controller.interface import Goal
from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.level_reach import level_reach
from sloshless.controller.nmpc.config import GuidanceConfig, LimitsConfig
from sloshless.controller.nmpc.errors import InfeasibleGoalError
from sloshless.controller.nmpc.guidance import Guidance
from sloshless.sims.goals_bench import random_scenarios
from tests.robots import shipped_robot

MANIP = LimitsConfig().manipulability_min
#: A goal of the table UR5e's (`bench goals --n 50 --seed 1` before the reach check): 0.83 m
#: high, where the tray is held only with the wrist the other way round from home.
HIGH = ((0.386, 0.249, 0.828), -0.5615)


def _tray(robot, base, q):
    p, R = robot.frame_pose(base, q, TRAY_FRAME)
    return np.asarray(p), R


@pytest.mark.parametrize("name", ["table-ur5e", "jackal-gen3"])
def test_a_goal_near_the_tray_is_reached_level_on_any_arm(name):
    robot = shipped_robot(name)
    base = (0.3, -0.2, 0.4)
    p0, R0 = _tray(robot, base, robot.home)
    goal, yaw = p0 + np.array([0.05, -0.08, 0.06]), yaw_of(R0) + 0.3
    r = level_reach(robot, base, robot.home, goal, yaw, MANIP)
    assert r.reached and r.fraction == 1.0 and r.reason == ""
    p, R = _tray(robot, base, r.q)
    assert np.linalg.norm(p - goal) < 1e-5
    tilt = math.acos(min(1.0, R[2, 2]))
    assert tilt < 1e-5 and abs(yaw_of(R) - yaw) < 1e-5
    assert np.all(r.q >= robot.lower) and np.all(r.q <= robot.upper)
    assert len(r.q) == robot.n_arm


def test_a_goal_beyond_the_wrists_branch_is_out_of_reach():
    robot = shipped_robot("table-ur5e")
    r = level_reach(robot, (0.0, 0.0, 0.0), robot.home, *HIGH, MANIP)
    assert not r.reached
    assert 0.0 < r.fraction < 1.0 and r.short_m > 0.01
    assert "arm cannot hold the tray" in r.reason or "limit" in r.reason


def test_the_fixed_base_plan_refuses_it_and_takes_the_posture_of_a_reachable_goal():
    robot = shipped_robot("table-ur5e")
    base = np.zeros(3)
    p0, R0 = _tray(robot, base, robot.home)
    with pytest.raises(InfeasibleGoalError, match="out of the reach of the arm on its fixed "
                       "base with the tray level.*m from the goal"):
        Guidance(robot, Goal(*HIGH), base, p0, robot.home, GuidanceConfig())
    goal = Goal(tuple(p0 + np.array([-0.1, 0.1, 0.15])), yaw_of(R0) + 0.2)
    g = Guidance(robot, goal, base, p0, robot.home, GuidanceConfig())
    assert g.direct
    q_goal = g.plan.goal_posture
    p, R = _tray(robot, base, q_goal)
    assert np.linalg.norm(p - np.asarray(goal.position)) < 1e-5
    assert np.allclose(g.posture(np.array([0.0, 0.5])), np.tile(q_goal, (2, 1)))
    # the tray's orientation there: level at the goal's heading
    R_goal = Rotation.from_euler("z", goal.yaw).as_matrix()
    assert np.linalg.norm(Rotation.from_matrix(R @ R_goal.T).as_rotvec()) < 1e-5


def test_a_moving_base_plans_as_before():
    robot = shipped_robot("jackal-gen3")
    p0, _ = _tray(robot, np.zeros(3), robot.home)
    g = Guidance(robot, Goal((2.0, 0.5, 0.8), 0.3), np.zeros(3), p0, robot.home,
                 GuidanceConfig())
    assert g.plan.goal_posture is None


def test_the_fixed_base_bench_draws_goals_within_level_reach():
    robot = shipped_robot("table-ur5e")
    for sc in random_scenarios(6, 3, robot):
        g = sc.goals[0]
        assert level_reach(robot, (0.0, 0.0, 0.0), robot.home, g.position, g.yaw,
                           MANIP).reached
