"""The ``rl-water`` controller: the shipped water policy in the one loop, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import ARM_BASE_FRAME, default_model
from sloshless.controller.registry import make_controller
from sloshless.controller.rl.errors import GoalOutOfReachError
from sloshless.controller.rl.water_policy import MlpPolicy, shipped_water_policy_path

pytest.importorskip("gymnasium")


def _episode(seed: int):
    from sloshless.sims.rl_water_env import WaterCarryEnv

    env = WaterCarryEnv()
    try:
        env.reset(seed=seed)
        return env.goal.copy(), env.joint_state[0]
    finally:
        env.close()


def _world(goal_ab: np.ndarray) -> tuple[float, float, float]:
    robot = default_model()
    p, R = robot.frame_pose(np.zeros(3), np.zeros(robot.n_arm), ARM_BASE_FRAME)
    return tuple(float(v) for v in p + R @ goal_ab)


def test_shipped_policy_says_how_it_was_made() -> None:
    pol = MlpPolicy.load(shipped_water_policy_path())
    assert pol.meta["command"].startswith("sloshless rl distill")
    assert pol.meta["history"][-1]["samples"] > 10_000
    assert pol.n_outputs == default_model().n_arm
    assert shipped_water_policy_path().stat().st_size < 2_000_000


def test_rl_carries_the_cup_through_the_loop() -> None:
    """The one loop's criterion (1 cm, at rest), the twin's cup: no spill, no slip."""
    from sloshless.sims.runner import run_scenario
    from sloshless.sims.water_eval import _scenario

    robot = default_model()
    for seed in (20_000, 20_001):
        goal, q0 = _episode(seed)
        sc = _scenario(f"w{seed}", robot, q0, np.array(_world(goal)), 0.0, CupConfig(), "rl-water")
        r = run_scenario(sc, robot=robot)
        assert r.controller == "rl-water"
        assert r.goals[0].reached, r.goals[0].message
        assert not r.spilled and r.max_cup_slip_m < 0.005
        assert r.goals[0].time_s < 10.0


def _state(q: np.ndarray, base=(0.0, 0.0, 0.0), t: float = 0.0) -> RobotState:
    return RobotState(t, np.asarray(base, dtype=float), np.zeros(2), np.asarray(q, dtype=float),
                      np.zeros(len(q)))


def test_rl_refuses_goals_out_of_reach_and_keeps_the_old_one() -> None:
    ctrl = make_controller("rl-water", default_model(), CupConfig())
    goal, q0 = _episode(20_002)
    ok = Goal(position=_world(goal))
    ctrl.set_goal(ok, _state(q0))
    with pytest.raises(GoalOutOfReachError, match="moves the arm only"):
        ctrl.set_goal(Goal(position=(3.0, 0.0, 0.8)), _state(q0))
    assert ctrl._goal == ok
    assert ctrl.step(_state(q0)).dq.shape == (default_model().n_arm,)
    assert ctrl.info.status == "ok" and "from the goal" in ctrl.info.message


def test_rl_stops_when_the_base_moves_or_the_arm_leaves_its_box() -> None:
    ctrl = make_controller("rl-water", default_model(), CupConfig())
    goal, q0 = _episode(20_003)
    ctrl.set_goal(Goal(position=_world(goal)), _state(q0))
    cmd = ctrl.step(_state(q0, base=(0.5, 0.0, 0.0), t=0.01))
    assert ctrl.info.status == "fallback" and "base moved" in ctrl.info.message
    np.testing.assert_array_equal(cmd.dq, 0.0)
    ctrl.set_goal(Goal(position=_world(goal)), _state(q0))
    q_bad = np.array(q0)
    q_bad[1] = ctrl.servo.upper[1] + 0.3
    cmd = ctrl.step(_state(q_bad, t=0.01))
    assert ctrl.info.status == "fallback" and "joint(s) 2" in ctrl.info.message
    np.testing.assert_array_equal(cmd.dq, 0.0)


def test_bad_rl_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="reach_tolerance"):
        make_controller("rl-water", default_model(), CupConfig(), {"reach_tolerance": -1})
    with pytest.raises(ValueError, match="polcy_path"):
        make_controller("rl-water", default_model(), CupConfig(), {"polcy_path": "x.npz"})
