"""The RL environments: API conformance, rewards, relabelling, physics of the cup variant."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sloshless.controller.rl  # noqa: F401  (registers the ids)
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.rl.config import ReachTaskConfig

REACH = "controller.rl:sloshless/KinovaReach-v0"
CUP = "controller.rl:sloshless/KinovaCupReach-v0"


@pytest.fixture(scope="module")
def reach_env():
    env = gymnasium.make(REACH)
    yield env
    env.close()


@pytest.fixture(scope="module")
def cup_env():
    env = gymnasium.make(CUP)
    yield env
    env.close()


@pytest.mark.parametrize("env_id", [REACH, CUP])
def test_env_checkers_pass(env_id: str) -> None:
    env = gymnasium.make(env_id)
    try:
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=False)
    finally:
        env.close()


def test_spaces_match_between_reach_and_cup(reach_env, cup_env) -> None:
    assert reach_env.observation_space == cup_env.observation_space
    assert reach_env.action_space == cup_env.action_space


def test_reset_is_seeded_and_goals_lie_in_the_workspace(reach_env) -> None:
    env = reach_env.unwrapped
    cfg = env.task.workspace
    goals = []
    for seed in range(10):
        obs, info = reach_env.reset(seed=seed)
        obs2, _ = reach_env.reset(seed=seed)
        np.testing.assert_array_equal(obs["desired_goal"], obs2["desired_goal"])
        np.testing.assert_array_equal(obs["observation"], obs2["observation"])
        g = obs["desired_goal"]
        assert g[2] >= cfg.min_height - 1e-6
        assert np.hypot(g[0], g[1]) >= cfg.min_radius - 1e-6
        assert g[3] == 0.0
        assert env.workspace.reachability(g[:3]).reachable
        goals.append(g)
    assert len({tuple(g) for g in goals}) == 10


def test_tray_pose_agrees_with_pinocchio(reach_env) -> None:
    env = reach_env.unwrapped
    rng = np.random.default_rng(3)
    model = default_model()
    for q in env.workspace.sample_postures(rng, 5):
        reach_env.reset(seed=0, options={"q": q})
        p_bullet, R_bullet = env.tray_pose()
        p_pin, R_pin = model.arm_fk(q, TRAY_FRAME)
        np.testing.assert_allclose(p_bullet, p_pin, atol=1e-5)
        np.testing.assert_allclose(R_bullet, R_pin, atol=1e-5)


def test_compute_reward_is_vectorised_and_matches_step_rewards(reach_env) -> None:
    for reward_type in ("sparse", "continuous"):
        env = gymnasium.make(REACH, reward_type=reward_type, tilt_weight=0.5)
        try:
            obs, _ = env.reset(seed=1)
            env.action_space.seed(1)
            ags, dgs, rewards = [], [], []
            for _ in range(40):
                obs, r, *_ = env.step(env.action_space.sample())
                ags.append(obs["achieved_goal"])
                dgs.append(obs["desired_goal"])
                rewards.append(r)
            batch = env.unwrapped.compute_reward(np.array(ags), np.array(dgs), [{}] * 40)
            assert batch.shape == (40,)
            np.testing.assert_array_equal(batch, np.array(rewards))
            d = np.linalg.norm(np.array(ags)[:, :3] - np.array(dgs)[:, :3], axis=1)
            tilt = np.abs(np.array(ags)[:, 3].astype(float))
            base = -(d > 0.02).astype(float) if reward_type == "sparse" else -d
            np.testing.assert_allclose(batch, base - 0.5 * tilt, rtol=1e-6, atol=1e-6)
        finally:
            env.close()


def test_sparse_reward_is_zero_inside_the_threshold(reach_env) -> None:
    env = reach_env.unwrapped
    g = np.array([0.3, -0.3, 0.5, 0.0], dtype=np.float32)
    near = g + np.array([0.015, 0.0, 0.0, 0.0], dtype=np.float32)
    far = g + np.array([0.025, 0.0, 0.0, 0.0], dtype=np.float32)
    assert env.compute_reward(near, g, {}) == 0.0
    assert env.compute_reward(far, g, {}) == -1.0


def test_her_relabelling_keeps_the_tilt_term() -> None:
    from stable_baselines3 import SAC, HerReplayBuffer

    env = gymnasium.make(REACH, tilt_weight=2.0, max_steps=32)
    try:
        model = SAC("MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer,
                    replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
                    learning_starts=10_000, buffer_size=1000, seed=0, device="cpu",
                    policy_kwargs={"net_arch": [16]})
        model.learn(96)  # three random episodes, no training
        buf = model.replay_buffer
        samples = buf.sample(256)
        ag = samples.next_observations["achieved_goal"].numpy()
        dg = samples.observations["desired_goal"].numpy()
        rewards = samples.rewards.numpy().ravel()
        d = np.linalg.norm(ag[:, :3] - dg[:, :3], axis=1)
        expected = -(d > 0.02).astype(float) - 2.0 * np.abs(ag[:, 3] - dg[:, 3])
        np.testing.assert_allclose(rewards, expected, atol=1e-5)
        relabelled = np.abs(dg[:, 3]) > 0  # desired tilt came from an achieved goal
        assert relabelled.any() and (~relabelled).any()
        distance_only = -(d > 0.02).astype(float)
        assert np.abs(rewards - distance_only).max() > 0.05  # the tilt term is present
    finally:
        env.close()


def test_position_mode_holds_still_at_its_own_target() -> None:
    wrapped = gymnasium.make(REACH, action_mode="position")
    try:
        env = wrapped.unwrapped
        wrapped.reset(seed=2, options={"q": kin.HOME_Q})
        a = env.servo.action_of_target(np.asarray(kin.HOME_Q))
        for _ in range(5):
            wrapped.step(a.astype(np.float32))
        q, dq = env.joint_state
        np.testing.assert_allclose(q, kin.HOME_Q, atol=1e-6)
        np.testing.assert_allclose(dq, 0.0, atol=1e-9)
        target = np.asarray(kin.HOME_Q) + np.radians([20, -10, 15, 0, 0, -20])
        for _ in range(40):  # 6.25 s
            wrapped.step(env.servo.action_of_target(target).astype(np.float32))
        np.testing.assert_allclose(env.joint_state[0], target, atol=1e-3)
    finally:
        wrapped.close()


def test_step_length_and_truncation() -> None:
    env = gymnasium.make(REACH, max_steps=5)
    try:
        env.reset(seed=0)
        for k in range(5):
            _, _, term, trunc, info = env.step(np.zeros(6, dtype=np.float32))
            assert not term
            assert trunc == (k == 4)
        assert info["t"] == pytest.approx(5 * 0.15625)
    finally:
        env.close()


def test_success_can_end_the_episode() -> None:
    env = gymnasium.make(REACH, terminate_on_success=True, distance_threshold=0.05,
                         action_mode="position")
    try:
        q_goal = np.asarray(kin.HOME_Q)
        p_goal = default_model().arm_fk(q_goal, TRAY_FRAME)[0]
        env.reset(seed=0, options={"goal": p_goal, "q": q_goal})
        _, r, term, _, info = env.step(env.unwrapped.servo.action_of_target(q_goal))
        assert info["is_success"] and term and r == 0.0
    finally:
        env.close()


def test_velocity_mode_moves_at_the_commanded_rate() -> None:
    env = gymnasium.make(REACH, action_mode="velocity", start="home")
    try:
        env.reset(seed=0)
        a = np.array([0.5, 0, 0, 0, 0, 0], dtype=np.float32)
        for _ in range(10):
            obs, *_ = env.step(a)
        _, dq = env.unwrapped.joint_state
        assert dq[0] == pytest.approx(0.5 * kin.VELOCITY_LIMITS[0])
        assert obs["observation"][12] == pytest.approx(0.5)
    finally:
        env.close()


def test_colliding_steps_are_undone() -> None:
    # Swing the shoulder down at full speed (joint 2 up by > 110 deg): the arm meets the base or
    # the ground and must stop there instead of passing through.
    env = gymnasium.make(REACH, action_mode="velocity", start="home",
                         workspace={"span_deg": (90, 145, 60, 60, 60, 60)})
    try:
        env.reset(seed=0)
        hit = False
        for _ in range(60):
            _, _, _, _, info = env.step(np.array([0, 1, 0, 0, 0, 0], dtype=np.float32))
            hit = hit or info["collision"]
        assert hit
        assert not env.unwrapped._in_collision()
    finally:
        env.close()


def test_cup_env_still_arm_keeps_the_water_in(cup_env) -> None:
    obs, info = cup_env.reset(seed=0, options={"q": kin.HOME_Q})
    assert info["spilled"] is False
    hold = np.zeros(6, dtype=np.float32)  # velocity mode: stand still
    for _ in range(4):
        obs, r, term, _, info = cup_env.step(hold)
    assert not info["spilled"] and not info["cup_fell"] and not term
    assert obs["achieved_goal"][3] < np.radians(2.0)  # cup upright on the level tray
    assert info["spill_margin"] > 0.9


def test_cup_env_violent_motion_spills() -> None:
    env = gymnasium.make(CUP, action_mode="velocity", start="home",
                         servo={"acceleration_limit": 50.0})
    try:
        env.reset(seed=0)
        spilled = False
        for k in range(12):
            a = np.array([1, -1, 1, 1, 1, 1], dtype=np.float32) * (1 if k % 2 == 0 else -1)
            _, r, term, _, info = env.step(a)
            spilled = spilled or info["spilled"] or info["cup_fell"]
            if term:
                break
        assert spilled
    finally:
        env.close()


def test_bad_settings_name_the_field() -> None:
    with pytest.raises(ValueError, match="reward_type"):
        gymnasium.make(REACH, reward_type="dense")
    with pytest.raises(ValueError, match="span_deg"):
        ReachTaskConfig(workspace={"span_deg": (0, 40, 60, 60, 60, 60)})


def test_water_tilt_source_tracks_the_slosh_model() -> None:
    env = gymnasium.make(REACH, tilt_source="water", tilt_weight=2.0)
    try:
        u = env.unwrapped
        q = u.workspace.sample_postures(np.random.default_rng(5), 1)[0]
        obs, info = env.reset(seed=1, options={"q": q})
        _, R = u.tray_pose()
        # Calm water on a tilted tray: level surface, so the slosh angle is the tray's tilt.
        assert obs["achieved_goal"][3] == pytest.approx(np.arccos(R[2, 2]), abs=1e-5)
        assert info["spill_margin"] > 0.5 and not info["spilled"]
        still = np.zeros(6, dtype=np.float32)
        for _ in range(3):
            obs, r, *_, info = env.step(still)
        assert obs["achieved_goal"][3] == pytest.approx(np.arccos(R[2, 2]), abs=1e-3)
        spilled = False
        for k in range(20):
            a = np.array([1, -1, 1, 1, 1, 1], dtype=np.float32) * (1 if k % 2 == 0 else -1)
            obs, r, *_, info = env.step(a)
            spilled = spilled or info["spilled"]
        assert spilled and u._water.sim.max_angle_deg > 40.0
        assert r == pytest.approx(env.unwrapped.compute_reward(
            obs["achieved_goal"], obs["desired_goal"], info))
    finally:
        env.close()


def test_water_model_divergence_counts_as_spilled_and_does_not_crash(monkeypatch) -> None:
    env = gymnasium.make(REACH, tilt_source="water")
    try:
        env.reset(seed=0)
        water = env.unwrapped._water

        def diverge(*args, **kwargs):
            raise ValueError("the slosh state diverged")

        monkeypatch.setattr(water, "step", diverge)
        obs, _, _, _, info = env.step(np.ones(6, dtype=np.float32))
        assert info["spilled"] and np.isfinite(obs["achieved_goal"]).all()
        monkeypatch.undo()
        obs, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert info["spilled"]  # latched for the episode
        env.reset(seed=1)
        _, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert not info["spilled"]
    finally:
        env.close()


@pytest.mark.parametrize("name", ["jackal-gen3", "ridgeback-ur5e"])
def test_another_robot_sizes_the_env_from_its_file(name: str) -> None:
    """A 7-joint Gen3 and a UR5e on an omni base: the spaces, joints, home and tray pose are the
    robot's own (its file), and the env passes both checkers."""
    from tests.robots import shipped_robot

    robot = shipped_robot(name)
    env = gymnasium.make(REACH, robot=robot, start="home")
    try:
        n = robot.n_arm
        assert env.observation_space["observation"].shape == (3 * n,)
        assert env.action_space.shape == (n,)
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=False)
        obs, info = env.reset(seed=4)
        q, _ = env.unwrapped.joint_state
        np.testing.assert_allclose(q, robot.home)
        np.testing.assert_allclose(obs["observation"][:n], np.sin(robot.home), atol=1e-6)
        p_pin, _ = robot.arm_fk(q, TRAY_FRAME)
        np.testing.assert_allclose(obs["achieved_goal"][:3], p_pin, atol=1e-5)
        a = np.zeros(n, dtype=np.float32)
        a[0] = 0.5  # the first joint asks for half its rate limit (within the servo's ramp)
        obs, _, _, _, info = env.step(a)
        _, dq1 = env.unwrapped.joint_state
        ramp = env.unwrapped.servo.a_max * env.unwrapped.task.dt
        assert dq1[0] == pytest.approx(min(0.5 * robot.velocity_limits[0], ramp), rel=1e-6)
        assert np.all(dq1[1:] == 0.0) and not info["collision"]
    finally:
        env.close()
