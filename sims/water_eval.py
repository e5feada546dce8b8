"""Evaluating the water policy: seeded arm-reach goals, judged by the one loop, beside the NMPC.

Each episode is a start posture and a tray goal drawn by the water environment
(:class:`sims.rl_water_env.WaterCarryEnv`, seeded ``seed, seed + 1, ...``). Every episode runs:

1. **In the environment on the twin** (``physics="twin"``): the seed's measure, the first time
   within 5 and 2 cm, with spills, cup slip and whether the cup fell.
2. **Through the one loop** (:func:`sims.runner.run_scenario`, the runner, service and benches'
   supervisor) with the ``rl-water`` controller: reached by the loop's criterion (1 cm, at rest)
   within 20 s, the time, spills and slip.
3. **The NMPC on the same goal** through the same loop, from the same start, given the yaw the
   policy's tray ended with (the policy does not choose one): the reference time.

Frames: goals in the arm base frame (the base stands at the world origin, heading 0). SI units.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, default_model
from sloshless.controller.rl.evaluate import run_episode
from sloshless.controller.rl.water_policy import MlpPolicy
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import Scenario

#: Time allowed per goal, s (the issue's and the seed's 20 s).
TIMEOUT_S = 20.0
#: Distances of the seed's table, m.
THRESHOLDS = (0.05, 0.02)


@dataclass
class WaterEpisode:
    """One episode's outcome (times in s, distances in m; ``None``: never)."""

    goal: tuple[float, float, float]
    q0: tuple[float, ...]
    env_first_hit_s: dict[str, float | None]
    env_spilled: bool
    env_cup_slip_m: float
    env_cup_fell: bool
    loop_reached: bool
    loop_time_s: float | None
    loop_spilled: bool
    loop_cup_slip_m: float
    loop_message: str
    nmpc_reached: bool | None = None
    nmpc_time_s: float | None = None
    nmpc_spilled: bool | None = None


def _scenario(name: str, robot: RobotModel, q0: np.ndarray, goal_world: np.ndarray, yaw: float,
              cup: CupConfig, controller: str) -> Scenario:
    return Scenario.model_validate({
        "name": name,
        "robot": {"base": {"x": 0.0, "y": 0.0, "yaw": 0.0}, "arm": [float(v) for v in q0]},
        "cup": cup.model_dump(),
        "controller": controller,
        "goals": [{"position": [float(v) for v in goal_world], "yaw": float(yaw),
                   "timeout": TIMEOUT_S}],
        "duration": TIMEOUT_S + 1.0,
    })


def run_water_eval(policy_path: str, episodes: int, seed: int, cup: CupConfig | None = None,
                   nmpc: bool = True, robot: RobotModel | None = None,
                   progress: Callable[[int, WaterEpisode], None] | None = None
                   ) -> dict[str, Any]:
    """Evaluate the water policy at ``policy_path`` on ``episodes`` seeded episodes.

    Returns the summary (rates in [0, 1], times in s) with ``per_episode``.
    """
    from sloshless.controller.rl.water_controller import WaterRlController
    from sloshless.sims.rl_water_env import WaterCarryEnv

    if episodes < 1:
        raise ValueError("episodes: need at least one")
    robot = robot or default_model()
    cup = cup or CupConfig()
    policy = MlpPolicy.load(policy_path)
    env = WaterCarryEnv(policy.task, robot, cup=cup.model_dump(), physics="twin",
                        terminate_on_success=False, max_steps=int(round(TIMEOUT_S
                                                                        / policy.task.dt)))
    p_ab, R_ab = robot.frame_pose(np.zeros(3), np.zeros(robot.n_arm), robot.arm_base_frame)
    # One controller for every goal: set_goal starts each afresh (and its workspace's reach
    # cloud is built once).
    ctrl = WaterRlController(robot, cup, {"policy_path": policy_path})
    out: list[WaterEpisode] = []
    try:
        for i in range(episodes):
            res = run_episode(lambda o: policy(o["observation"]), env, seed=seed + i,
                              thresholds=THRESHOLDS)
            goal = env.goal.copy()
            q0 = env.start_posture
            goal_world = p_ab + R_ab @ goal
            sc = _scenario(f"water-{seed + i}", robot, q0, goal_world, 0.0, cup, "rl-water")
            r = run_scenario(sc, robot=robot, controller=ctrl)
            g = r.goals[0]
            ep = WaterEpisode(
                goal=tuple(float(v) for v in goal), q0=tuple(float(v) for v in q0),
                env_first_hit_s=res.first_hit_s, env_spilled=res.spilled,
                env_cup_slip_m=res.cup_slip_m, env_cup_fell=res.cup_fell,
                loop_reached=bool(g.reached), loop_time_s=g.time_s, loop_spilled=r.spilled,
                loop_cup_slip_m=r.max_cup_slip_m, loop_message=g.message)
            if nmpc:
                yaw = _tray_yaw(robot, R_ab, env.joint_state[0])
                sc_n = _scenario(f"water-{seed + i}-nmpc", robot, q0, goal_world, yaw, cup,
                                 "nmpc")
                rn = run_scenario(sc_n, robot=robot)
                ep.nmpc_reached = bool(rn.goals[0].reached)
                ep.nmpc_time_s = rn.goals[0].time_s if rn.goals[0].reached else None
                ep.nmpc_spilled = rn.spilled
            out.append(ep)
            if progress is not None:
                progress(i, ep)
    finally:
        env.close()
    return summarise_water(out)


def _tray_yaw(robot: RobotModel, R_world_armbase: np.ndarray, q: np.ndarray) -> float:
    """The world yaw of the tray at posture ``q`` (where the policy's environment run ended:
    the goal yaw the NMPC is given), rad."""
    _, R = robot.arm_fk(q, TRAY_FRAME)
    R = R_world_armbase @ R
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _rate(values: list[bool]) -> float:
    return float(np.mean(values)) if values else 0.0


def summarise_water(episodes: list[WaterEpisode]) -> dict[str, Any]:
    """The numbers ``rl eval --env water`` prints (see :func:`run_water_eval`)."""
    n = len(episodes)
    loop_times = [e.loop_time_s for e in episodes if e.loop_reached and e.loop_time_s]
    both = [(e.loop_time_s, e.nmpc_time_s) for e in episodes
            if e.loop_reached and e.loop_time_s and e.nmpc_time_s]
    out: dict[str, Any] = {
        "episodes": n,
        "reached_rate": _rate([e.loop_reached for e in episodes]),
        "spilled_rate": _rate([e.loop_spilled or e.env_spilled for e in episodes]),
        "max_cup_slip_m": max(max(e.loop_cup_slip_m, e.env_cup_slip_m) for e in episodes),
        "cup_fell_rate": _rate([e.env_cup_fell for e in episodes]),
        "time_s_p50": float(np.median(loop_times)) if loop_times else None,
        "time_s_mean": float(np.mean(loop_times)) if loop_times else None,
        "success_rate_by_threshold": {
            k: _rate([e.env_first_hit_s[k] is not None for e in episodes])
            for k in episodes[0].env_first_hit_s},
        "env_spilled_rate": _rate([e.env_spilled for e in episodes]),
    }
    if any(e.nmpc_reached is not None for e in episodes):
        out["nmpc"] = {
            "reached_rate": _rate([bool(e.nmpc_reached) for e in episodes]),
            "spilled_rate": _rate([bool(e.nmpc_spilled) for e in episodes]),
            "time_s_p50": (float(np.median([e.nmpc_time_s for e in episodes if e.nmpc_time_s]))
                           if any(e.nmpc_time_s for e in episodes) else None),
        }
        if both:
            ratios = [a / b for a, b in both]
            out["time_ratio_to_nmpc_p50"] = float(np.median(ratios))
            out["time_ratio_to_nmpc_mean"] = float(np.mean(ratios))
    out["failures"] = [asdict(e) for e in episodes if not e.loop_reached or e.loop_spilled
                       or e.env_spilled]
    out["per_episode"] = [asdict(e) for e in episodes]
    return out
