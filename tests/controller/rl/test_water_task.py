"""The water task: its servo, its environment against the twin, the reward, the spill, the
teacher, and the policy file."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.kinematics import default_model
from sloshless.controller.rl.servo import AccelerationServo
from sloshless.controller.rl.waiter_teacher import WaiterTeacher
from sloshless.controller.rl.water_policy import MlpPolicy
from sloshless.controller.rl.water_task import (
    WaterTaskConfig,
    observation_size,
    water_observation,
)

pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def env():
    from sloshless.sims.rl_water_env import WaterCarryEnv

    e = WaterCarryEnv()
    yield e
    e.close()


def _teacher(env) -> WaiterTeacher:
    return WaiterTeacher(env.robot, env.servo, env.workspace, period=env.task.dt)


def test_servo_bounds_jerk_rate_and_the_box() -> None:
    robot = default_model()
    task = WaterTaskConfig()
    servo = AccelerationServo(task, robot)
    rng = np.random.default_rng(3)
    q = servo.centre()
    dq = np.zeros(robot.n_arm)
    ddq = np.zeros(robot.n_arm)
    h = 0.01
    for _ in range(2000):
        a = rng.choice([-1.0, 1.0], size=robot.n_arm)
        q1, dq1, ddq1 = servo.update(a, q, dq, ddq, h)
        stopped = (q1 <= servo.lower) | (q1 >= servo.upper)
        free = ~stopped & (np.abs(dq1) < servo.v_max - 1e-12)
        assert np.all(np.abs(ddq1[free] - ddq[free]) <= servo.j_max[free] * h + 1e-9)
        assert np.all(np.abs(dq1) <= servo.v_max + 1e-12)
        assert np.all((q1 >= servo.lower) & (q1 <= servo.upper))
        assert np.all(np.abs(ddq1) <= servo.a_max + 1e-9)
        q, dq, ddq = q1, dq1, ddq1


def test_observation_layout_and_size(env) -> None:
    obs, info = env.reset(seed=5)
    n = env.robot.n_arm
    assert obs["observation"].shape == (observation_size(n),)
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (n,)
    q, dq = env.joint_state
    x = obs["observation"]
    np.testing.assert_allclose(x[:n], np.sin(q), atol=1e-6)
    goal = np.asarray(obs["desired_goal"][:3], dtype=float)
    tray = np.asarray(obs["achieved_goal"][:3], dtype=float)
    np.testing.assert_allclose(x[-3:], tray, atol=1e-6)
    np.testing.assert_allclose(x[-9:-6], (goal - tray) / 0.1, atol=1e-5)
    assert info["distance"] == pytest.approx(np.linalg.norm(goal - tray), abs=1e-6)
    assert not info["spilled"] and not info["arrived"]


def test_reward_is_distance_and_slosh_and_a_spill_ends_the_episode(env) -> None:
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(0)
    spilled_at = None
    for k in range(400):  # bang-bang accelerations: the water must go over the rim
        a = np.sign(np.sin(np.arange(env.robot.n_arm) + k / 4.0)) * (1 if rng.random() < 0.9
                                                                       else -1)
        obs, reward, terminated, truncated, info = env.step(a)
        slosh = float(obs["achieved_goal"][3])
        expected = -info["distance"] - env.task.tilt_weight * slosh
        if info["spilled"]:
            spilled_at = k
            assert terminated
            assert reward == pytest.approx(expected - env.task.spill_penalty, abs=1e-5)
            break
        assert reward == pytest.approx(expected, abs=1e-5)
        assert not terminated
    assert spilled_at is not None, "violent motion must spill the water"


def test_kinematic_environment_matches_the_twin() -> None:
    """The same actions in both plants: the tray and the water agree."""
    from sloshless.sims.rl_water_env import WaterCarryEnv

    kin = WaterCarryEnv(physics="kinematic")
    twin = WaterCarryEnv(physics="twin")
    try:
        teacher = _teacher(kin)
        o1, _ = kin.reset(seed=21)
        o2, _ = twin.reset(seed=21)
        gaps, slosh = [], []
        for _ in range(100):  # 2 s of a move
            q, dq = kin.joint_state
            a = teacher.action(q, dq, kin.joint_acceleration, kin.goal)
            o1, _, _, _, i1 = kin.step(a)
            o2, _, _, _, i2 = twin.step(a)
            gaps.append(np.linalg.norm(o1["achieved_goal"][:3] - o2["achieved_goal"][:3]))
            slosh.append(abs(i1["slosh_deg"] - i2["slosh_deg"]))
        assert max(gaps) < 0.01  # the twin's arm follows the servo's rates
        assert np.median(slosh) < 2.0 and max(slosh) < 6.0  # the same water
        assert i2["cup_slip_m"] < 0.005 and not i2["spilled"]
    finally:
        kin.close()
        twin.close()


def test_teacher_carries_the_cup_to_seeded_goals(env) -> None:
    teacher = _teacher(env)
    for seed in (31, 32, 33):
        env.reset(seed=seed)
        info = {"arrived": False}
        for _ in range(400):
            q, dq = env.joint_state
            _, _, terminated, _, info = env.step(
                teacher.action(q, dq, env.joint_acceleration, env.goal))
            if info["arrived"] or terminated:
                break
        assert info["arrived"] and not info["spilled"], (seed, info)


def test_policy_file_round_trip_and_errors(tmp_path) -> None:
    rng = np.random.default_rng(1)
    layers = [(rng.normal(size=(8, 5)), rng.normal(size=8)),
              (rng.normal(size=(2, 8)), rng.normal(size=2))]
    pol = MlpPolicy(layers, {"task": WaterTaskConfig().model_dump(mode="json"), "k": 1})
    path = tmp_path / "p.npz"
    pol.save(path)
    back = MlpPolicy.load(path)
    x = rng.normal(size=(3, 5))
    np.testing.assert_allclose(back(x), pol(x), atol=1e-5)
    assert back.meta["k"] == 1 and back.task == WaterTaskConfig()
    assert np.all(np.abs(back(x)) <= 1.0)
    with pytest.raises(ValueError, match="expected 5 numbers"):
        back(np.zeros(4))
    with pytest.raises(FileNotFoundError, match="no such file"):
        MlpPolicy.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(ValueError, match="not a water policy"):
        MlpPolicy.load(tmp_path / "other.npz")


def test_water_observation_resolves_the_last_centimetres() -> None:
    n = default_model().n_arm
    z = np.zeros(n)
    one = np.ones(n)
    near = water_observation(z, z, z, one, one, np.zeros(4), 10.0, np.zeros(2),
                             np.zeros(3), np.array([0.01, 0.0, 0.0]), z)
    assert near[-6] == pytest.approx(np.tanh(0.5))
    assert near[-9] == pytest.approx(0.1)


def test_level_ik_puts_the_tray_level_at_the_goal_near_the_arm(env) -> None:
    from sloshless.controller.kinematics import TRAY_FRAME
    from sloshless.controller.rl.level_ik import LevelIk

    ik = LevelIk(env.robot, env.servo.lower, env.servo.upper, env.workspace)
    for seed in (41, 42, 43):
        env.reset(seed=seed)
        q, _ = env.joint_state
        x = ik.solve(q, env.goal)
        p, R = env.robot.arm_fk(x, TRAY_FRAME)
        assert np.linalg.norm(p - env.goal) < 0.003
        assert np.degrees(np.arccos(R[2, 2])) < 5.0  # the task's goals are level within 5 deg
        assert np.all((x >= env.servo.lower) & (x <= env.servo.upper))
        # The solution near the arm: at the goal posture itself, it stays there.
        np.testing.assert_allclose(ik.solve(x, env.goal), x, atol=1e-3)
