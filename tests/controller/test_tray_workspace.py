"""The tray's box derived from each robot: its arm's level reach, ahead of its root, above its
base, the same every run, and what the NMPC keeps the tray in unless its config says
otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.nmpc.arm_turn import turn_postures
from sloshless.controller.nmpc.config import LimitsConfig, NmpcConfig
from sloshless.controller.tray_workspace import (
    CARRY_TILT_DEG,
    tray_workspace,
)
from tests.robots import shipped_description, shipped_robot

ROBOTS = ("jackal-j2n6s300", "jackal-gen3", "ridgeback-ur5e", "table-ur5e")


@pytest.mark.parametrize("name", ROBOTS)
def test_the_box_is_the_arms_level_reach_ahead_of_its_root_and_above_its_base(name: str) -> None:
    description, robot = shipped_description(name), shipped_robot(name)
    box = tray_workspace(description)
    lo, hi = np.array(box.lower), np.array(box.upper)
    assert np.all(hi - lo > 0.5)  # a working volume, not a sliver
    # home holds the tray inside it
    assert box.contains(description.home_tray_pose()[:3, 3])
    # ahead of the arm's root (home holds the tray ahead of it on every shipped robot)
    root = description.T_base_root[:3, 3]
    assert lo[0] >= root[0] - 1e-9
    # above the base's top by more than the tray's thickness, never below it
    length, width, thickness = description.spec.tray.size
    top = description.spec.base.height
    assert lo[2] >= top + thickness
    assert lo[2] <= top + thickness + 0.5 * np.hypot(length, width) * np.sin(
        np.radians(CARRY_TILT_DEG)) + 0.05
    # within the arm's reach of its shoulder
    shoulder, reach = robot.arm_reach()
    assert np.all(hi <= shoulder + reach) and np.all(lo >= shoulder - reach)


def test_the_box_is_the_same_on_every_run_and_sized_by_the_arm() -> None:
    description = shipped_description("table-ur5e")
    first = tray_workspace(description)
    tray_workspace.cache_clear()
    assert tray_workspace(description) == first
    # the UR5e on its table reaches far lower (its table top, not a 0.29 m chassis) and less
    # high than the Jaco2 on its Jackal
    jaco = tray_workspace(shipped_description("jackal-j2n6s300"))
    assert first.lower[2] < 0.1 < 0.3 < jaco.lower[2]
    assert first.upper[2] < jaco.upper[2] - 0.1


def test_every_posture_the_jaco2_turns_the_tray_through_lies_in_its_box() -> None:
    """The box takes nothing from the turns the default robot's guidance was tuned with."""
    description, robot = shipped_description("jackal-j2n6s300"), shipped_robot("jackal-j2n6s300")
    box = tray_workspace(description)
    g = NmpcConfig().guidance
    unbounded = ((-9.0,) * 3, (9.0,) * 3)
    for bounded, free in zip(
            turn_postures(robot, robot.home, g.shoulder_turn, g.shoulder_rate, g.arm_turn,
                          g.arm_turn_rate, (box.lower, box.upper)),
            turn_postures(robot, robot.home, g.shoulder_turn, g.shoulder_rate, g.arm_turn,
                          g.arm_turn_rate, unbounded), strict=True):
        assert (bounded.lower, bounded.upper) == (free.lower, free.upper)
        for s in np.linspace(bounded.lower, bounded.upper, 15):
            p, _ = robot.frame_pose((0.0, 0.0, 0.0), bounded.q(s)[0], TRAY_FRAME)
            assert box.contains(p)


def test_the_nmpc_keeps_the_tray_in_its_robots_box_unless_the_config_sets_one() -> None:
    for name in ("jackal-j2n6s300", "table-ur5e"):
        description = shipped_description(name)
        box = tray_workspace(description)
        limits = NmpcConfig().for_robot(description).limits
        assert (limits.workspace_lower, limits.workspace_upper) == (box.lower, box.upper)
    # the default config is the default robot's
    default = LimitsConfig()
    jaco = tray_workspace(shipped_description("jackal-j2n6s300"))
    assert default.workspace_lower == pytest.approx(jaco.lower)
    # a corner the config sets is kept, the other is the robot's
    own = NmpcConfig.model_validate({"limits": {"workspace_lower": [0.2, -0.5, 0.0]}})
    limits = own.for_robot(shipped_description("table-ur5e")).limits
    assert limits.workspace_lower == (0.2, -0.5, 0.0)
    assert limits.workspace_upper == tray_workspace(shipped_description("table-ur5e")).upper
