"""Random goals from random starts: does every goal finish, level, without a spill or a stall?

:func:`random_scenarios` draws ``n`` one-goal scenarios (seeded): a start anywhere in a 6 x 6 m
arena (base x, y in [-3, 3] m, any heading, arm home) and a goal there too (tray x, y in
[-3, 3] m, height in :data:`Z_RANGE`, any yaw), at least :data:`MIN_DISTANCE` from the start's
base so it is never inside the chassis; the default cup. A fixed base stands at the origin and
its goals lie where its arm reaches (:func:`_fixed_goal`). :func:`run_goals` runs them with
``nmpc`` through the runner's loop (:func:`sims.runner.run_scenario`, the one supervisor:
reached, level, stalls) and sums up what ``sloshless bench goals`` prints.
"""

from __future__ import annotations

import math

import numpy as np

from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, default_model
from sloshless.controller.level_reach import level_reach
from sloshless.controller.nmpc.config import MANIPULABILITY_MIN
from sloshless.controller.tray_workspace import tray_workspace
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import Scenario

#: Half the arena's side, m.
HALF_SIDE = 3.0
#: Tray goal heights, m (the shipped shelves' range).
Z_RANGE = (0.65, 0.95)
#: Least distance of a goal from the start's base origin, m.
MIN_DISTANCE = 0.6
#: Time allowed per goal, s.
TIMEOUT_S = 25.0
#: A fixed base's goals: within this fraction of the arm's reach bound from its shoulder
#: (:meth:`RobotModel.arm_reach`) and beyond :data:`FIXED_AXIS_FRACTION` of it from the
#: vertical through the shoulder (where the first joint's axis makes the arm singular), at
#: least :data:`FIXED_MIN_MOVE` m from the tray at home, turned by at most
#: :data:`FIXED_MAX_TURN` rad from its heading there.
FIXED_REACH_FRACTION = 0.8
FIXED_AXIS_FRACTION = 0.25
FIXED_MIN_MOVE = 0.1
FIXED_MAX_TURN = 0.8


def random_scenarios(n: int, seed: int, robot: RobotModel | None = None,
                     timeout_s: float = TIMEOUT_S) -> list[Scenario]:
    """``n`` seeded one-goal scenarios (module docstring) for ``robot`` (default: the shipped
    one), ``timeout_s`` per goal (the scenario lasts 2 s more).

    Raises:
        ValueError: ``n`` < 1.
    """
    if n < 1:
        raise ValueError("n must be >= 1")
    robot = robot or default_model()
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        if not robot.base_motion.moves:
            bx = by = byaw = 0.0
            (gx, gy, gz), gyaw = _fixed_goal(robot, rng)
        else:
            bx, by, gx, gy = rng.uniform(-HALF_SIDE, HALF_SIDE, 4)
            if math.hypot(gx - bx, gy - by) < MIN_DISTANCE:
                continue
            byaw, gyaw = rng.uniform(-math.pi, math.pi, 2)
            gz = rng.uniform(*Z_RANGE)
        out.append(Scenario.model_validate({
            "name": f"random-{seed}-{len(out)}",
            "robot": {"base": {"x": bx, "y": by, "yaw": byaw}, "arm": "home"},
            "cup": {"radius": 0.035, "height": 0.10, "fill_height": 0.07, "mass": 0.05,
                    "friction": 0.5},
            "controller": "nmpc",
            "goals": [{"position": [gx, gy, gz], "yaw": gyaw, "timeout": timeout_s}],
            "duration": timeout_s + 2.0,
            "arena": {"x": [-HALF_SIDE - 1.5, HALF_SIDE + 1.5],
                      "y": [-HALF_SIDE - 1.5, HALF_SIDE + 1.5]},
        }))
    return out


def _fixed_goal(robot: RobotModel, rng: np.random.Generator
                ) -> tuple[tuple[float, float, float], float]:
    """A goal ``(position m, yaw rad)`` for an arm on a fixed base at the origin: uniform in the
    box the NMPC keeps the tray in (the robot's :func:`controller.tray_workspace.tray_workspace`,
    ``base_link``), within :data:`FIXED_REACH_FRACTION` of the arm's reach of its shoulder and
    away from the vertical through it (:data:`FIXED_AXIS_FRACTION`), at least
    :data:`FIXED_MIN_MOVE` from the tray at home, its heading within :data:`FIXED_MAX_TURN` of
    the home tray's, and the arm able to carry the tray there level from home
    (:func:`controller.level_reach.level_reach`: the NMPC refuses a goal it cannot)."""
    box = tray_workspace(robot.description)
    lo, hi = np.asarray(box.lower, float), np.asarray(box.upper, float)
    shoulder, reach = robot.arm_reach()
    p_home, R_home = robot.frame_pose((0.0, 0.0, 0.0), robot.home, TRAY_FRAME)
    yaw_home = math.atan2(R_home[1, 0], R_home[0, 0])
    while True:
        p = rng.uniform(lo, hi)
        if (np.linalg.norm(p - shoulder) <= FIXED_REACH_FRACTION * reach
                and np.linalg.norm(p[:2] - shoulder[:2]) >= FIXED_AXIS_FRACTION * reach
                and np.linalg.norm(p - p_home) >= FIXED_MIN_MOVE):
            yaw = yaw_home + float(rng.uniform(-FIXED_MAX_TURN, FIXED_MAX_TURN))
            if level_reach(robot, (0.0, 0.0, 0.0), robot.home, p, yaw,
                           MANIPULABILITY_MIN).reached:
                return (float(p[0]), float(p[1]), float(p[2])), yaw


def run_goals(n: int, seed: int, robot: RobotModel | None = None, progress=None) -> dict:
    """``{"n", "reached", "spilled", "stalls", "time_s_p50", "time_s_max", "failures"}``:
    goals reached, runs that spilled, stalls detected (and re-planned), the reach times of the
    reached goals (s) and, for each goal not reached, spilled or stalled, what happened."""
    robot = robot or default_model()
    reached, spilled, stalls, times, failures = 0, 0, 0, [], []
    for sc in random_scenarios(n, seed, robot):
        r = run_scenario(sc, robot=robot)
        g = r.goals[0]
        reached += g.reached
        spilled += r.spilled
        stalls += r.stalls
        if g.reached:
            times.append(float(g.time_s))
        if not g.reached or r.spilled or r.stalls:
            failures.append({"scenario": sc.name, "start": list(sc.robot.base.model_dump()
                                                                .values()),
                             "goal": [*g.position, g.yaw], "stop_reason": r.stop_reason,
                             "pos_err_m": g.pos_err_m, "spilled": r.spilled,
                             "stalls": r.stalls, "time_s": g.time_s})
        if progress is not None:
            progress(sc.name, g.reached)
    return {"n": n, "reached": reached, "spilled": spilled, "stalls": stalls,
            "time_s_p50": float(np.median(times)) if times else None,
            "time_s_max": max(times) if times else None, "failures": failures}
