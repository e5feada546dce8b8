"""The replay's segment switch: the next segment starts on the trajectory's own clock."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import default_model
from sloshless.controller.nmpc.dynamics import ModelLayout
from sloshless.controller.nmpc.time_optimal import Segment
from sloshless.controller.replay import TrajectoryReplay

TAU = 0.01


def _segment(x_from: float, x_to: float, T: float, n: int = 10) -> Segment:
    """A synthetic segment: the base's x from ``x_from`` to ``x_to`` m over ``T`` s, at rest."""
    X = np.zeros((n + 1, ModelLayout(1).nx))
    X[:, 0] = np.linspace(x_from, x_to, n + 1)
    return Segment(X=X, U=np.zeros((n, 8)), T=T)


def _state(t: float) -> RobotState:
    return RobotState(t=t, base_pose=np.zeros(3), base_twist=np.zeros(2), q=np.zeros(6),
                      dq=np.zeros(6))


@pytest.fixture
def replay():
    segs = [_segment(0.0, 1.0, 1.0), _segment(1.0, 2.0, 2.0), _segment(2.0, 3.0, 1.0)]
    r = TrajectoryReplay(default_model(), segs, TAU)
    r.set_goal(Goal(position=(1.0, 0.0, 0.8)), _state(0.5))
    return r


def test_a_goal_reached_at_the_segment_end_starts_the_next_on_the_plan_clock(replay):
    assert replay.segment_t0 == pytest.approx(0.5)
    # counted reached a tick late: the next segment still starts where the last one ended
    replay.set_goal(Goal(position=(2.0, 0.0, 0.8)), _state(1.5 + TAU))
    assert replay.segment_t0 == pytest.approx(1.5)
    assert replay.reference(1.0)[0] == pytest.approx(1.5)  # half way along segment 1
    # early (at rest inside the tolerance in the last ticks): it holds the end until the plan's
    replay.set_goal(Goal(position=(3.0, 0.0, 0.8)), _state(3.5 - 3 * TAU))
    assert replay.segment_t0 == pytest.approx(3.5)
    assert replay.reference(-3 * TAU)[0] == pytest.approx(2.0)


def test_a_goal_reached_late_starts_the_next_segment_then(replay):
    replay.set_goal(Goal(position=(2.0, 0.0, 0.8)), _state(2.17))  # after a servo onto the goal
    assert replay.segment_t0 == pytest.approx(2.17)
    assert replay.segment_start(4.17 + 2 * TAU) == pytest.approx(4.17)  # within the slack
    assert replay.segment_start(4.17 + 3 * TAU) == pytest.approx(4.17 + 3 * TAU)  # past it


def test_no_goal_holds_the_current_segment(replay):
    replay.set_goal(None, _state(0.9))
    assert replay.segment_t0 == pytest.approx(0.5)
    assert replay.reference(5.0)[0] == pytest.approx(1.0)
