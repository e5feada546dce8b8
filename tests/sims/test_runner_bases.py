"""Scenarios on an omnidirectional and on a fixed base (issue 28): the NMPC, the guidance and the
twin driven by the base's own velocity inputs (:mod:`controller.base_motion`). One cold NMPC
compile per robot (cached after)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import GoalSpec, load_scenario, scenarios_dir
from tests.robots import shipped_robot

pytestmark = pytest.mark.slow


class _PoseLog:
    """A loop hook keeping the base pose of every tick (m, m, rad)."""

    def __init__(self, poses: list[np.ndarray]) -> None:
        self.poses = poses

    def __call__(self, obs, controller, twin) -> None:
        self.poses.append(np.asarray(twin.state().base_pose, float).copy())


def _carried(result) -> None:
    assert result.all_reached, [g.message for g in result.goals]
    assert not result.spilled and not result.cup_fell
    assert result.max_cup_slip_m < 5e-3
    assert result.controller_fallbacks == 0


def test_an_omni_base_drives_sideways_to_a_goal_beside_it() -> None:
    """The UR5e on the Ridgeback-class base takes goal-side (the goal 1.5 m to the left) by
    driving sideways while it turns (a diff-drive base turns in place first, then drives along
    its heading); the cup carried, not spilled."""
    robot = shipped_robot("ridgeback-ur5e")
    scenario = load_scenario(scenarios_dir() / "goal-side.yaml")
    poses: list[np.ndarray] = []
    result = run_scenario(scenario, "nmpc", robot=robot, hooks=[_PoseLog(poses)])
    _carried(result)
    poses = np.array(poses)
    moved = np.hypot(poses[:, 0], poses[:, 1])
    first = poses[np.argmax(moved > 0.05)]  # 5 cm from the start
    assert first[1] > 0.04  # to the left
    # its way so far points well off its heading: it moved sideways
    off = math.atan2(first[1], first[0]) - first[2]
    assert abs(math.atan2(math.sin(off), math.cos(off))) > math.radians(45)


def test_a_fixed_arm_reaches_goals_within_its_reach_and_refuses_one_beyond() -> None:
    robot = shipped_robot("table-ur5e")
    poses: list[np.ndarray] = []
    result = run_scenario(load_scenario(scenarios_dir() / "table-reach.yaml"), "nmpc",
                          robot=robot, hooks=[_PoseLog(poses)])
    _carried(result)
    assert np.all(np.array(poses) == 0.0)  # the base never moved
    far = run_scenario(load_scenario(scenarios_dir() / "straight-2m.yaml"), "nmpc", robot=robot)
    assert not far.all_reached and far.goals[0].time_s is None
    assert "out of reach of the arm on its fixed base" in far.goals[0].message
    p, _ = robot.frame_pose([0.0, 0.0, 0.0], robot.home, TRAY_FRAME)
    assert far.max_tray_speed_mps < 1e-3 and p[2] > 0.0  # it stayed at home


def test_a_fixed_arm_refuses_a_goal_in_reach_that_needs_its_wrist_the_other_way_round() -> None:
    """0.83 m high, 0.46 m from the shoulder's axis: inside the reach sphere, but the tray is
    held level there only with the wrist half a turn from home's (issue 28's missed goals)."""
    robot = shipped_robot("table-ur5e")
    sc = load_scenario(scenarios_dir() / "table-reach.yaml")
    sc = sc.model_copy(update={"duration": 3.0, "goals": [
        GoalSpec(position=(0.386, 0.249, 0.828), yaw=-0.5615, timeout=2.0)]})
    result = run_scenario(sc, "nmpc", robot=robot)
    g = result.goals[0]
    assert not result.all_reached and g.time_s is None
    assert "with the tray level from its posture now" in g.message
    assert "m from the goal" in g.message
    assert result.max_tray_speed_mps < 1e-3  # it never moved


def test_an_omni_base_keeps_its_forearm_clear_of_the_cup() -> None:
    """Random goal 14 of ``bench goals --seed 1`` on the UR5e on its omni base: a high goal
    behind and to the side, where the forearm used to sweep into the cup and knock it over
    (before the NMPC kept the arm clear of its payload). Carried, nothing touched the cup."""
    from sloshless.sims.goals_bench import random_scenarios

    robot = shipped_robot("ridgeback-ur5e")
    scenario = random_scenarios(15, 1, robot)[14]

    class _ArmOnCup:
        """A loop hook: the arm's links touching a payload object (the twin's contacts)."""

        def __init__(self) -> None:
            self.touches: list[tuple[str, str]] = []

        def __call__(self, obs, controller, twin) -> None:
            self.touches += twin.arm_payload_contacts()

    touches = _ArmOnCup()
    result = run_scenario(scenario, "nmpc", robot=robot, hooks=[touches])
    assert result.all_reached and not result.spilled and not result.cup_fell
    assert touches.touches == []
