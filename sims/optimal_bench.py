"""The time-optimal transport reference per scenario, against the NMPC, replayed on the twin.

:func:`optimal_reference` runs a scenario with ``nmpc`` through the one loop
(:func:`sims.runner.run_scenario`; a loop hook records the NMPC's model state every tick), then
solves the scenario's time-optimal transport offline
(:func:`controller.nmpc.time_optimal.time_optimal_transport`: IPOPT, free final time, direct
multiple shooting with the NMPC's own dynamics, constraints and limits, each goal reached as the
runner's own :class:`ReachCriteria` counts it, at rest, with :data:`REACH_MARGIN` inside its
tolerances so that a replay tracking the optimum is counted reached at the optimum's end),
warm-started from the NMPC's run resampled to ``N`` nodes
per goal, and replays the optimum on the twin through the same loop
(:class:`controller.replay.TrajectoryReplay`: the optimal velocities open loop plus light
tracking feedback), so the optimum is also checked against the twin's physics: reached, spilled,
slid. Scenarios with moving obstacles are excluded (the reference would need each obstacle's
motion as a function of the free final time); static ones are constraints (the NMPC's obstacle
rows). The NMPC runs without its solve-time budget (``solver.time_budget_ms: None``), so its
time is the controller's own and not a loaded machine's (a late solve falls back and slows it:
on estop-turn 3.35 s instead of 2.90 s at a load average of 9 on this 2-core VM).
``sloshless bench optimal`` runs it over the shipped scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sloshless.controller.interface import GoalTolerance
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.costs import obstacle_params
from sloshless.controller.nmpc.time_optimal import resample_guess, time_optimal_transport
from sloshless.controller.replay import TrajectoryReplay
from sloshless.sims.loop import ReachCriteria, Scene, TrayObservation, build_controller
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import Scenario

#: The optimum ends each goal within this fraction of the runner's tolerances. On the full
#: tolerance it ends on all three edges at once (1.0000 cm, 2.00° yaw, 2.00° tilt on two-goal),
#: where the runner's strict ``<`` leaves a replay that tracks it to 0.5 µm outside: not counted
#: reached at the plan's end, the replay then servoed onto the goal for 0.67 s and started the next
#: segment with the water in another phase than the plan's, and spilled (module docstring).
REACH_MARGIN = 0.95


@dataclass(frozen=True)
class OptimalResult:
    """One scenario's reference (the fields ``sloshless bench optimal`` prints).

    Attributes:
        scenario: scenario name.
        optimal_time_s: the time-optimal transport through every goal, s (None: IPOPT failed).
        nmpc_time_s: the NMPC's time through every goal on the twin, s (None: not reached).
        ratio: ``nmpc_time_s / optimal_time_s``.
        goals: goals in the scenario.
        n_intervals: shooting intervals per goal.
        ipopt_status: IPOPT's return status.
        ipopt_iterations: its iterations.
        solve_s: wall time of the solve, s.
        optimal_goal_times_s: the optimum's time to each goal, s.
        nmpc_goal_times_s: the NMPC's, s.
        replay_reached: the optimum replayed on the twin reached every goal.
        replay_time_s: its time through every goal, s (None: not reached).
        replay_spilled: water spilled in the replay.
        replay_max_slip_m: largest slide of any object in the replay, m.
        replay_fell: an object fell in the replay.
        nmpc_spilled: water spilled in the NMPC's run.
    """

    scenario: str
    optimal_time_s: float | None
    nmpc_time_s: float | None
    ratio: float | None
    goals: int
    n_intervals: int
    ipopt_status: str
    ipopt_iterations: int
    solve_s: float
    optimal_goal_times_s: list[float]
    nmpc_goal_times_s: list[float | None]
    replay_reached: bool | None
    replay_time_s: float | None
    replay_spilled: bool | None
    replay_max_slip_m: float | None
    replay_fell: bool | None
    nmpc_spilled: bool


def excluded_reason(scenario: Scenario) -> str | None:
    """Why ``scenario`` has no reference, or None."""
    moving = [o.name for o in scenario.obstacles if o.moving]
    if moving:
        return (f"moving obstacles ({', '.join(moving)}): the reference would need their motion "
                "as a function of the free final time")
    return None


class _Record:
    """Loop hook: the controller's model state every tick, and when each goal began and ended."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.x: list[np.ndarray] = []
        self.given: dict[int, float] = {}
        self.ended: dict[int, tuple[str, float]] = {}

    def __call__(self, obs: TrayObservation, controller, twin) -> None:
        self.t.append(obs.t)
        self.x.append(controller.model_state(twin.state()))

    def goal_event(self, index, goal, status, t, message) -> None:
        if status == "active":
            self.given[index] = float(t)
        else:
            self.ended[index] = (status, float(t))


def optimal_reference(scenario: Scenario, N: int = 100, *, robot: RobotModel | None = None,
                      criteria: ReachCriteria | None = None, replay: bool = True,
                      max_iter: int = 3000) -> OptimalResult:
    """The NMPC's run of ``scenario``, its time-optimal reference and the replay (module
    docstring).

    Raises:
        ValueError: a scenario with moving obstacles (:func:`excluded_reason`), ``N`` < 2, or
            a scenario the twin refuses.
    """
    reason = excluded_reason(scenario)
    if reason is not None:
        raise ValueError(f"scenario {scenario.name!r}: {reason}")
    if N < 2:
        raise ValueError(f"N must be at least 2, got {N}")
    robot = robot or default_model()
    criteria = criteria or ReachCriteria()
    scene = Scene.from_scenario(scenario)
    cfg = NmpcConfig.model_validate(scene.config_for("nmpc") or {})
    # the NMPC's own time, not a loaded machine's: no solve counts as late (a late one falls back)
    cfg = cfg.model_copy(update={"solver": cfg.solver.model_copy(update={"time_budget_ms": None})})
    ctrl = build_controller("nmpc", robot, scene, cfg)
    rec = _Record()
    res = run_scenario(scenario, "nmpc", robot=robot, controller=ctrl, criteria=criteria,
                       hooks=[rec])
    nmpc_times = [g.time_s if g.reached else None for g in res.goals]
    nmpc_time = sum(nmpc_times) if all(t is not None for t in nmpc_times) else None
    t, X = np.asarray(rec.t), np.asarray(rec.x)
    x0 = X[0].copy()
    L = ctrl.layout
    x0[L.nu], x0[L.acc], x0[L.slosh_all] = 0.0, 0.0, 0.0  # the start, at rest
    jerk = np.asarray(ctrl.config.limits.jerk)
    guesses = []
    for i in range(len(scenario.goals)):
        t0 = rec.given.get(i)
        _, t1 = rec.ended.get(i, ("", t[-1]))
        if t0 is None:  # never given: a straight guess of 3 s from the last goal's end
            seg = guesses[-1][0][-1] if guesses else x0
            guesses.append((np.tile(seg, (N + 1, 1)), np.zeros((N, ctrl.layout.n_nu)), 3.0))
            continue
        m = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
        guesses.append(resample_guess(t[m] - t0, X[m], N, jerk, ctrl.layout))
    static = [o for o in scenario.obstacles if not o.moving]
    obstacles = obstacle_params(static, np.zeros(1)) if static else None
    tol = GoalTolerance(criteria.position_tol_m, criteria.yaw_tol_deg,
                        criteria.level_tol_deg).scaled(REACH_MARGIN)
    opt = time_optimal_transport(ctrl.model, ctrl.path_constraints, ctrl.config, x0,
                                 [g.to_goal() for g in scenario.goals], guesses, N=N,
                                 tolerance=tol, obstacles=obstacles, max_iter=max_iter)
    t_opt = opt.time_s if opt.success else None
    rep = None
    if replay and opt.success:
        rep = run_scenario(scenario, robot=robot, criteria=criteria,
                           controller=TrajectoryReplay(robot, opt.segments,
                                                       scenario.twin.control_dt))
    rep_times = [g.time_s for g in rep.goals] if rep is not None and rep.all_reached else None
    return OptimalResult(
        scenario=scenario.name, optimal_time_s=t_opt, nmpc_time_s=nmpc_time,
        ratio=nmpc_time / t_opt if nmpc_time is not None and t_opt else None,
        goals=len(scenario.goals), n_intervals=N, ipopt_status=opt.status,
        ipopt_iterations=opt.iterations, solve_s=opt.solve_s,
        optimal_goal_times_s=[s.T for s in opt.segments], nmpc_goal_times_s=nmpc_times,
        replay_reached=None if rep is None else rep.all_reached,
        replay_time_s=None if rep_times is None else float(sum(rep_times)),
        replay_spilled=None if rep is None else rep.spilled,
        replay_max_slip_m=None if rep is None else rep.max_cup_slip_m,
        replay_fell=None if rep is None else rep.cup_fell,
        nmpc_spilled=res.spilled,
    )
