"""The shipped policy and the ``rl`` controller built on it."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import sloshless.controller.rl.policy as policy_mod
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.registry import make_controller
from sloshless.controller.rl.errors import GoalOutOfReachError, RlExtraMissingError
from sloshless.controller.rl.evaluate import run_episode
from sloshless.controller.rl.policy import load_policy, read_policy_meta, shipped_policy_path
from sloshless.controller.rl.train import policy_fn

REACH = "controller.rl:sloshless/KinovaReach-v0"


@pytest.fixture(scope="module")
def shipped():
    return load_policy(shipped_policy_path())


def test_shipped_policy_is_small_and_says_where_it_came_from() -> None:
    path = shipped_policy_path()
    assert path.stat().st_size < 4_000_000
    meta = read_policy_meta(path)
    assert meta["command"].startswith("sloshless rl ")
    assert meta["train"]["method"] == "her"
    assert "task" in meta


def test_shipped_policy_reaches_fixed_goals(shipped) -> None:
    model, task, _ = shipped
    env = gymnasium.make(REACH, config=task)
    try:
        pol = policy_fn(model)
        results = [run_episode(pol, env, seed=50_000 + i) for i in range(6)]
    finally:
        env.close()
    reached = [r.first_hit_s["0.02"] is not None for r in results]
    assert sum(reached) >= 5, [r.final_distance for r in results]
    assert np.median([r.final_distance for r in results]) < 0.02


def _world_goal(q: np.ndarray, base_pose=(0.0, 0.0, 0.0)) -> Goal:
    p, _ = default_model().frame_pose(base_pose, q, TRAY_FRAME)
    return Goal(position=tuple(float(v) for v in p))


def _closed_loop(ctrl, q0: np.ndarray, goal: Goal, base_pose=(0.0, 0.0, 0.0),
                 seconds: float = 20.0):
    """Run the controller at 100 Hz on an ideal velocity-controlled arm (q += dq dt)."""
    dt = 0.01
    q, dq = q0.copy(), np.zeros(6)
    ctrl.last_dq = None
    base = np.asarray(base_pose, dtype=float)

    def state(t: float) -> RobotState:
        return RobotState(t=t, base_pose=base, base_twist=np.zeros(2), q=q.copy(), dq=dq.copy())

    ctrl.set_goal(goal, state(0.0))
    for k in range(int(seconds / dt)):
        cmd = ctrl.step(state(k * dt))
        assert cmd.v == 0.0 and cmd.omega == 0.0 and cmd.is_finite()
        assert np.all(np.abs(cmd.dq) <= np.asarray(kin.VELOCITY_LIMITS) + 1e-9)
        dq = np.asarray(cmd.dq, dtype=float)
        q = q + dq * dt
    ctrl.last_dq = dq
    p, _ = default_model().frame_pose(base, q, TRAY_FRAME)
    return float(np.linalg.norm(p - np.asarray(goal.position))), q


def test_rl_controller_drives_the_arm_to_world_goals(shipped) -> None:
    ctrl = make_controller("rl", default_model(), CupConfig())
    assert ctrl.name == "rl"
    ws = ctrl.workspace
    rng = np.random.default_rng(7)
    starts = ws.sample_postures(rng, 3)
    goals = ws.sample_postures(rng, 3)
    base_pose = (1.0, -0.5, 0.7)  # anywhere in the world: the goal moves with it
    dists = []
    for q0, qg in zip(starts, goals, strict=True):
        d, _ = _closed_loop(ctrl, q0, _world_goal(qg, base_pose), base_pose)
        dists.append(d)
    assert all(d <= 0.02 for d in dists), dists
    assert ctrl.info.status == "ok"
    assert "from the goal" in ctrl.info.message


def test_rl_controller_holds_still_at_the_goal(shipped) -> None:
    ctrl = make_controller("rl", default_model(), CupConfig())
    rng = np.random.default_rng(8)
    q0, qg = ctrl.workspace.sample_postures(rng, 2)
    d, _ = _closed_loop(ctrl, q0, _world_goal(qg))
    assert d <= 0.02
    assert ctrl.info.message.startswith("holding")
    np.testing.assert_array_equal(ctrl.last_dq, 0.0)
    free = make_controller("rl", default_model(), CupConfig(), {"hold_distance": None})
    d_free, _ = _closed_loop(free, q0, _world_goal(qg))
    assert not free.info.message.startswith("holding")


def test_rl_controller_rejects_goals_out_of_reach_and_keeps_the_old_goal(shipped) -> None:
    ctrl = make_controller("rl", default_model(), CupConfig())
    q0 = np.asarray(kin.HOME_Q)
    s = RobotState(t=0.0, base_pose=np.zeros(3), base_twist=np.zeros(2), q=q0, dq=np.zeros(6))
    ok_goal = _world_goal(q0)
    ctrl.set_goal(ok_goal, s)
    with pytest.raises(GoalOutOfReachError) as err:
        ctrl.set_goal(Goal(position=(3.0, 0.0, 0.8)), s)
    assert "base still" in str(err.value) and err.value.reason
    assert ctrl._goal == ok_goal  # unchanged
    with pytest.raises(GoalOutOfReachError, match="above the arm base"):
        ctrl.set_goal(Goal(position=(0.6, 0.0, 0.1)), s)


def test_rl_controller_idles_without_goal_and_stops_when_the_base_moves(shipped) -> None:
    ctrl = make_controller("rl", default_model(), CupConfig())
    q0 = np.asarray(kin.HOME_Q)
    s = RobotState(t=0.0, base_pose=np.zeros(3), base_twist=np.zeros(2), q=q0, dq=np.zeros(6))
    cmd = ctrl.step(s)
    assert np.all(cmd.dq == 0) and ctrl.info.status == "idle"
    ctrl.set_goal(_world_goal(ctrl.workspace.sample_postures(np.random.default_rng(1))[0]), s)
    ctrl.step(s)
    moved = RobotState(t=0.01, base_pose=np.array([0.5, 0.0, 0.0]), base_twist=np.zeros(2),
                       q=q0, dq=np.zeros(6))
    cmd = ctrl.step(moved)
    assert np.all(cmd.dq == 0) and ctrl.info.status == "fallback"
    ctrl.set_goal(None, s)
    assert ctrl.info.status == "idle"


def test_goal_frame_conversion_uses_the_base_pose(shipped) -> None:
    ctrl = make_controller("rl", default_model(), CupConfig())
    base_pose = np.array([0.3, 0.2, 1.0])
    q = np.asarray(kin.HOME_Q)
    goal = _world_goal(q, base_pose)
    p_ab = ctrl.goal_in_arm_base(goal, base_pose)
    p_ref, _ = default_model().arm_fk(q, TRAY_FRAME)
    np.testing.assert_allclose(p_ab, p_ref, atol=1e-9)


def test_missing_rl_extra_gives_a_clear_error(monkeypatch) -> None:
    monkeypatch.setattr(policy_mod, "missing_extra", lambda: "stable_baselines3")
    with pytest.raises(RlExtraMissingError, match="pip install 'sloshless\\[rl\\]'"):
        policy_mod.RlController  # noqa: B018
    with pytest.raises(ImportError):
        make_controller("rl", default_model(), CupConfig())
    with pytest.raises(RlExtraMissingError):
        load_policy(shipped_policy_path())


def test_bad_controller_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="reach_tolerance"):
        make_controller("rl", default_model(), CupConfig(), {"reach_tolerance": -1})
    with pytest.raises(ValueError, match="polcy_path"):
        make_controller("rl", default_model(), CupConfig(), {"polcy_path": "x.zip"})
