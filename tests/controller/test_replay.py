"""The replay's segment switch (the next segment starts on the trajectory's own clock), and
the replay of an omnidirectional and of a fixed base."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import default_model
from sloshless.controller.nmpc.dynamics import ModelLayout
from sloshless.controller.nmpc.layout import StateLayout
from sloshless.controller.nmpc.time_optimal import Segment
from sloshless.controller.replay import ReplayGains, TrajectoryReplay
from tests.robots import shipped_robot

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


def _moving_segment(L: StateLayout, vel: np.ndarray, T: float = 1.0, n: int = 10) -> Segment:
    """A segment at the constant generalized velocity ``vel`` (``n_nu``) from the origin."""
    X = np.zeros((n + 1, L.nx))
    X[:, L.nu] = vel
    for k in range(n + 1):  # the pose and joints where that velocity takes them
        t = k * T / n
        X[k, L.pose] = L.base.integrate(np.zeros(3), vel[:L.n_base], t)
        X[k, L.arm] = vel[L.n_base:] * t
    return Segment(X=X, U=np.zeros((n, L.n_nu)), T=T)


def _state_on(L: StateLayout, x: np.ndarray, t: float) -> RobotState:
    return RobotState(t=t, base_pose=x[L.pose].copy(), base_twist=x[L.nu][:L.n_base].copy(),
                      q=x[L.arm].copy(), dq=x[L.nu][L.n_base:].copy())


def test_an_omni_base_is_replayed_sideways_with_its_own_arm():
    robot = shipped_robot("ridgeback-ur5e")
    L = StateLayout.for_robot(robot)
    vel = np.zeros(L.n_nu)
    vel[1], vel[2] = 0.3, 0.2  # sideways 0.3 m/s, turning 0.2 rad/s
    vel[L.n_base] = 0.1  # the arm's first joint
    seg = _moving_segment(L, vel)
    r = TrajectoryReplay(robot, [seg], TAU)
    r.set_goal(Goal(position=(0.0, 0.3, 0.8)), _state_on(L, seg.X[0], 0.0))
    # the reference follows the base's own motion between the nodes (an arc, sideways)
    mid = r.reference(0.55)
    np.testing.assert_allclose(mid[L.pose], L.base.integrate(np.zeros(3), vel[:L.n_base], 0.55),
                               atol=1e-9)
    cmd = r.step(_state_on(L, mid, 0.55))
    assert cmd.vy == pytest.approx(0.3) and cmd.v == pytest.approx(0.0, abs=1e-9)
    assert cmd.omega == pytest.approx(0.2)
    assert cmd.dq.shape == (L.n_arm,) and cmd.dq[0] == pytest.approx(0.1)
    # off the track sideways: an omni base drives back sideways, it does not steer
    off = mid.copy()
    yaw = off[L.pose][2]
    off[L.pose.start:L.pose.start + 2] += 0.01 * np.array([-np.sin(yaw), np.cos(yaw)])
    cmd_off = r.step(_state_on(L, off, 0.55))
    assert cmd_off.vy == pytest.approx(0.3 - ReplayGains().along * 0.01)
    assert cmd_off.omega == pytest.approx(0.2)


def test_a_fixed_base_replays_only_its_arm():
    robot = shipped_robot("table-ur5e")
    L = StateLayout.for_robot(robot)
    assert L.n_base == 0
    vel = np.full(L.n_nu, 0.05)
    seg = _moving_segment(L, vel)
    r = TrajectoryReplay(robot, [seg], TAU)
    assert r.step(_state_on(L, seg.X[0], 0.0)).dq.shape == (L.n_arm,)  # idle: still
    r.set_goal(Goal(position=(0.5, 0.2, 0.5)), _state_on(L, seg.X[0], 0.0))
    cmd = r.step(_state_on(L, r.reference(0.3), 0.3))
    assert (cmd.v, cmd.vy, cmd.omega) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(cmd.dq, vel, atol=1e-9)
