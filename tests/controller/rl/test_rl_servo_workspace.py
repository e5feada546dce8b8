"""The RL task's building blocks: joint servo, workspace sampler and reach check, rewards."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.rl.config import ReachTaskConfig, WorkspaceConfig
from sloshless.controller.rl.servo import JointServo
from sloshless.controller.rl.spaces import compute_reward, goal_vector, observation_vector
from sloshless.controller.rl.workspace import Workspace
from tests.robots import shipped_robot


@pytest.fixture(scope="module")
def workspace() -> Workspace:
    return Workspace()


def test_position_servo_reaches_its_target_within_the_limits() -> None:
    task = ReachTaskConfig(action_mode="position")
    servo = JointServo(task)
    q = np.asarray(kin.HOME_Q, dtype=float)
    dq = np.zeros(6)
    target = q + np.radians([30, -20, 25, -40, 35, 50])
    a = servo.action_of_target(target)
    h = 0.01
    prev = dq
    for _ in range(800):
        q, dq = servo.update(a, q, dq, h)
        assert np.all(np.abs(dq) <= servo.v_max + 1e-12)
        assert np.all(np.abs(dq - prev) <= task.servo.acceleration_limit * h + 1e-12)
        prev = dq
    np.testing.assert_allclose(q, target, atol=1e-3)
    np.testing.assert_allclose(dq, 0.0, atol=1e-2)


def test_position_servo_does_not_overshoot() -> None:
    servo = JointServo(ReachTaskConfig(action_mode="position"))
    q = np.asarray(kin.HOME_Q, dtype=float)
    dq = np.zeros(6)
    target = q + np.radians([60, 0, 0, 0, 0, 0])
    a = servo.action_of_target(target)
    worst = -np.inf
    for _ in range(1000):
        q, dq = servo.update(a, q, dq, 0.01)
        worst = max(worst, q[0] - target[0])
    assert worst < np.radians(0.5)


def test_servo_keeps_joints_in_the_box() -> None:
    task = ReachTaskConfig(action_mode="velocity")
    servo = JointServo(task)
    q, dq = np.asarray(kin.HOME_Q, dtype=float), np.zeros(6)
    for _ in range(2000):
        q, dq = servo.update(np.ones(6), q, dq, 0.01)
    np.testing.assert_allclose(q, servo.upper)
    assert np.all(dq == 0.0)


def test_unwrap_shifts_continuous_joints_only() -> None:
    servo = JointServo(ReachTaskConfig())
    q = np.asarray(kin.HOME_Q, dtype=float)
    shifted = q + 2 * np.pi * np.array([1, 0, 0, -1, 2, 1])
    np.testing.assert_allclose(servo.unwrap(shifted), q, atol=1e-12)
    q2 = q.copy()
    q2[1] += 0.3
    np.testing.assert_allclose(servo.unwrap(q2), q2)


def test_joint_box_respects_the_hardware_limits() -> None:
    lower, upper = WorkspaceConfig(span_deg=(180.0,) * 6).joint_box(default_model())
    assert lower[1] == pytest.approx(np.radians(47)) and upper[1] == pytest.approx(np.radians(313))
    assert lower[2] == pytest.approx(np.radians(19))  # home 57.4 deg - 180 is below the limit
    assert upper[2] == pytest.approx(kin.HOME_Q[2] + np.pi)
    assert upper[0] - lower[0] == pytest.approx(2 * np.pi)  # continuous: a full turn


def test_batched_fk_matches_pinocchio(workspace: Workspace) -> None:
    rng = np.random.default_rng(0)
    Q = rng.uniform(workspace.lower, workspace.upper, size=(600, 6))
    p, R = workspace.tray_poses(Q)
    model = default_model()
    for i in (0, 17, 599):
        p_ref, R_ref = model.arm_fk(Q[i], TRAY_FRAME)
        np.testing.assert_allclose(p[i], p_ref, atol=1e-12)
        np.testing.assert_allclose(R[i], R_ref, atol=1e-12)


def test_sampled_postures_satisfy_the_workspace_bounds(workspace: Workspace) -> None:
    rng = np.random.default_rng(1)
    Q = workspace.sample_postures(rng, 50)
    p, R = workspace.tray_poses(Q)
    cfg = workspace.config
    assert np.all(Q >= workspace.lower) and np.all(Q <= workspace.upper)
    assert np.all(np.degrees(np.arccos(R[:, 2, 2])) <= cfg.max_tilt_deg + 1e-9)
    assert np.all(p[:, 2] >= cfg.min_height)
    assert np.all(np.hypot(p[:, 0], p[:, 1]) >= cfg.min_radius)
    again = workspace.sample_postures(np.random.default_rng(1), 50)
    np.testing.assert_array_equal(Q, again)


def test_reachability_accepts_workspace_goals_and_explains_rejections(
        workspace: Workspace) -> None:
    rng = np.random.default_rng(2)
    Q = workspace.sample_postures(rng, 5)
    for p in workspace.tray_poses(Q)[0]:
        r = workspace.reachability(p)
        assert r.reachable and r.distance < 0.005 and r.reason == ""
        p_fk, R_fk = default_model().arm_fk(r.q, TRAY_FRAME)
        np.testing.assert_allclose(p_fk, p, atol=0.005)
    far = workspace.reachability(np.array([1.5, 0.0, 0.4]))
    assert not far.reachable and "nearest reachable tray position" in far.reason
    assert far.distance > 0.5
    low = workspace.reachability(np.array([0.4, 0.0, -0.2]))
    assert not low.reachable and "above the arm base" in low.reason
    axis = workspace.reachability(np.array([0.05, 0.0, 0.5]))
    assert not axis.reachable and "axis" in axis.reason


def test_compute_reward_scalar_and_batch() -> None:
    task = ReachTaskConfig(tilt_weight=1.5)
    g = goal_vector([0.3, -0.2, 0.5], 0.0)
    a = goal_vector([0.3, -0.2, 0.51], 0.2)
    r = compute_reward(a, g, {}, task)
    assert isinstance(r, float) and r == pytest.approx(-1.5 * 0.2, rel=1e-6)
    batch = compute_reward(np.stack([a, a, g]), np.stack([g, g, g]), [{}] * 3, task)
    assert batch.shape == (3,)
    np.testing.assert_allclose(batch, [r, r, 0.0], rtol=1e-6)
    cont = ReachTaskConfig(reward_type="continuous")
    assert compute_reward(a, g, {}, cont) == pytest.approx(-0.01, rel=1e-5)
    grid = compute_reward(np.tile(a, (2, 3, 1)), np.tile(g, (2, 3, 1)), None, cont)
    assert grid.shape == (2, 3)


def test_observation_encoding() -> None:
    v_max = np.asarray(kin.VELOCITY_LIMITS)
    q = np.asarray(kin.HOME_Q)
    obs = observation_vector(q, 0.5 * v_max, v_max)
    assert obs.dtype == np.float32 and obs.shape == (18,)
    np.testing.assert_allclose(obs[:6], np.sin(q), atol=1e-6)
    np.testing.assert_allclose(obs[6:12], np.cos(q), atol=1e-6)
    np.testing.assert_allclose(obs[12:], 0.5)
    np.testing.assert_allclose(observation_vector(q + 2 * np.pi, 0 * q, v_max)[:12], obs[:12],
                               atol=1e-5)


def test_a_seven_joint_arm_gets_its_own_joint_box_and_limits() -> None:
    robot = shipped_robot("jackal-gen3")
    lower, upper = WorkspaceConfig().joint_box(robot)
    span = np.radians([90, 40, 60, 60, 60, 60, 60])  # the default half-widths, root to tip
    np.testing.assert_allclose(lower, np.maximum(robot.home - span, robot.lower))
    np.testing.assert_allclose(upper, np.minimum(robot.home + span, robot.upper))
    assert np.any(lower > robot.home - span)  # a joint limit of the Gen3's URDF clips the box
    servo = JointServo(ReachTaskConfig(), robot)
    np.testing.assert_allclose(servo.v_max, robot.velocity_limits)
    np.testing.assert_array_equal(servo.continuous, robot.continuous_mask)
    q = Workspace(WorkspaceConfig(), robot).sample_postures(np.random.default_rng(0), 3)
    assert q.shape == (3, 7) and np.all((q >= lower) & (q <= upper))
    with pytest.raises(ValueError, match="workspace.span_deg: 6 half-widths for an arm of 7"):
        WorkspaceConfig(span_deg=(60.0,) * 6).joint_box(robot)
