"""The goals the service accepts on a fixed base (app.workspace): within the arm's reach of its
shoulder, one line naming the distance beyond it (issue 28)."""

from __future__ import annotations

import pytest

from sloshless.app.errors import InfeasibleGoalError
from sloshless.app.settings import ArenaBounds
from sloshless.app.workspace import Workspace
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from tests.robots import shipped_robot


def test_a_fixed_arm_takes_goals_within_its_reach_and_refuses_one_beyond() -> None:
    robot = shipped_robot("table-ur5e")
    ws = Workspace.for_robot(robot, ArenaBounds())
    assert ws.fixed_reach is not None
    home, _ = robot.frame_pose([0.0, 0.0, 0.0], robot.home, TRAY_FRAME)
    ws.check(home, (0.0, 0.0, 0.0))
    ws.check((0.5, 0.3, 0.55), (0.0, 0.0, 0.0))  # table-reach's first goal
    with pytest.raises(InfeasibleGoalError, match=r"^\(2, 0, 0\.75\) m is beyond the reach of "
                       r"the arm on its fixed base: \d\.\d{3} m from its shoulder, which "
                       r"reaches \d\.\d{3} m$"):
        ws.check((2.0, 0.0, 0.75), (0.0, 0.0, 0.0))
    # the same goal is within reach of the arm standing 1.5 m further on
    ws.check((2.0, 0.0, 0.75), (1.5, 0.0, 0.0))


def test_a_moving_base_has_no_such_bound() -> None:
    ws = Workspace.for_robot(default_model(), ArenaBounds())
    assert ws.fixed_reach is None
    ws.check((2.0, 0.0, 0.75), (0.0, 0.0, 0.0))
