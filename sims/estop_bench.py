"""E-stops injected into NMPC transports on the twin: how fast and how safely the stopping MPC
stops, against the minimum time any controller could stop in under the same constraints.

:func:`inject_estop` runs a scenario's first goal with ``nmpc`` through the runner's closed loop
(:func:`sims.runner.run_scenario`, a loop hook), engages the loop's e-stop at ``at_s`` (the
stopping MPC, :meth:`NmpcController.emergency_stop`, through :mod:`sims.braking`) and watches
the robot come to rest (:func:`sims.loop.at_rest`): the stop time and
distance, spills, slides. The model state at that instant is solved offline for its minimum
stopping time (:func:`controller.nmpc.min_time.min_time_stop`, IPOPT, free final time, the
NMPC's own dynamics and constraints). ``sloshless bench estop`` sweeps the stop time over the
shipped scenarios.

Like with like: the measured stop ends when the twin meets the loop's rest criteria
(:class:`sims.loop.ReachCriteria`: speeds below ``rest_speed_mps``, rates below
``rest_rate_radps``); the optimum is solved twice, to exact rest (velocity and acceleration
zero: ``optimal_stop_time_s``) and to the same rest criteria on every axis
(``optimal_rest_time_s``, :data:`rest_tolerance` on the base and joint rates and
``rest_speed_mps`` on the tray's speed, the twin's whole set). The stop is timed on the model
too: ``model_rest_time_s``, when the controller's command chain (the model's velocity and
acceleration) is exactly at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.nmpc.controller import NmpcController
from sloshless.controller.nmpc.min_time import MinTimeResult, min_time_stop
from sloshless.sims.closed_loop import ClosedLoop
from sloshless.sims.fault_injection import check_injection_times, run_first_goal
from sloshless.sims.loop import ReachCriteria, TrayObservation, at_rest
from sloshless.sims.scenario import Scenario


@dataclass(frozen=True)
class EstopResult:
    """One injected e-stop (the fields ``sloshless bench estop`` prints).

    Attributes:
        scenario: scenario name.
        at_s: when the e-stop came, s after the goal was given.
        speed_mps: the tray's speed then, m/s.
        stop_time_s: from the e-stop to rest (:func:`sims.loop.at_rest`), s; None: not in time.
        stop_distance_m: how far the tray went meanwhile, m.
        spilled: water left a container (over the whole run).
        max_cup_slip_m: largest slide of any object on its support, m.
        optimal_stop_time_s: the offline minimum-time stop from the same state to exact rest, s
            (None if IPOPT failed).
        optimal_rest_time_s: the same, to the loop's rest criteria (:func:`rest_tolerance`), s.
        model_rest_time_s: from the e-stop until the command chain is exactly at rest, s.
        stop_mpc_ticks: ticks the stopping MPC commanded (the rest: its fallback and the hold).
    """

    scenario: str
    at_s: float
    speed_mps: float
    stop_time_s: float | None
    stop_distance_m: float
    spilled: bool
    max_cup_slip_m: float
    optimal_stop_time_s: float | None
    stop_mpc_ticks: int
    optimal_rest_time_s: float | None = None
    model_rest_time_s: float | None = None


def rest_tolerance(criteria: ReachCriteria, n_nu: int | None = None) -> np.ndarray:
    """The loop's rest criteria per generalized velocity (``n_nu``; default: the default
    robot's): base ``v`` below ``rest_speed_mps``, ``omega`` and the joint rates below
    ``rest_rate_radps``."""
    if n_nu is None:
        from sloshless.controller.nmpc.layout import STATE

        n_nu = STATE.n_nu
    return np.array([criteria.rest_speed_mps] + [criteria.rest_rate_radps] * (n_nu - 1))


class _Estop:
    """Loop hook: the loop's e-stop at ``at_s`` (:meth:`ClosedLoop.estop`, as the service's
    ``POST /api/estop``); then watches the robot come to rest."""

    def __init__(self, at_s: float, criteria: ReachCriteria) -> None:
        self.at_s, self.criteria = at_s, criteria
        self.t0: float | None = None
        self.x0: np.ndarray | None = None
        self.p0 = np.zeros(3)
        self.speed = self.distance = 0.0
        self.stop_time: float | None = None
        self.model_rest: float | None = None
        self.mpc_ticks = 0
        self.loop: ClosedLoop | None = None

    def bind(self, loop: ClosedLoop) -> None:
        self.loop = loop

    def __call__(self, obs: TrayObservation, controller, twin) -> None:
        if self.t0 is None:
            if obs.t < self.at_s - 1e-9:
                return
            state = twin.state()
            self.t0, self.speed, self.p0 = obs.t, obs.tray_speed, obs.p_world_tray.copy()
            self.x0 = controller.model_state(state)
            self.loop.estop("e-stop (bench)")
            return
        self.mpc_ticks += controller.info.stop == "mpc"
        if self.model_rest is None:
            x = controller.model_state(twin.state())
            L = controller.layout
            if np.all(x[L.nu] == 0.0) and np.all(x[L.acc] == 0.0):
                self.model_rest = obs.t - self.t0
        if self.stop_time is None:
            self.distance = float(np.linalg.norm(obs.p_world_tray - self.p0))
            if at_rest(obs, self.criteria):
                self.stop_time = obs.t - self.t0


def _min_time(ctrl: NmpcController, x0: np.ndarray, guesses: tuple[float, ...],
              warm: MinTimeResult | None = None, **kw: object) -> MinTimeResult | None:
    """The minimum stop from ``x0``: IPOPT started from ``warm`` (a solution), then from each
    guess (s) in turn, until one converges; None: none did."""
    starts: list[tuple[float, MinTimeResult | None]] = [(1.0, warm)] if warm else []
    for t_guess, w in starts + [(t, None) for t in dict.fromkeys(guesses)]:
        mt = min_time_stop(ctrl.model, ctrl.path_constraints, ctrl.config, x0, t_guess=t_guess,
                           warm=w, **kw)
        if mt.success:
            return mt
    return None


def inject_estop(scenario: Scenario, at_s: float, *, watch_s: float = 4.0,
                 robot: RobotModel | None = None, optimal: bool = True) -> EstopResult:
    """Run ``scenario``'s first goal with ``nmpc``; e-stop at ``at_s`` (s); watch ``watch_s`` s.

    Raises:
        ValueError: ``at_s`` or ``watch_s`` negative or not finite, or a scenario the twin
            refuses.
    """
    check_injection_times(at_s, watch_s, "at_s")
    criteria = ReachCriteria(stall_s=600.0)  # an e-stopped goal is not re-planned
    hook = _Estop(float(at_s), criteria)
    res, ctrl = run_first_goal(scenario, at_s + watch_s, hook, criteria, robot)
    t_opt = t_rest = None
    if optimal and hook.x0 is not None:
        exact = _min_time(ctrl, hook.x0, (hook.stop_time or 1.0, 1.0))
        t_opt = exact.time_s if exact else None
        # the exact-rest optimum is feasible for the looser set, so IPOPT starts from it:
        # from a braking guess alone it did not always converge (estop-turn at 1 s from the
        # stop's 0.72 s; goal-side at 1 s from either guess; once from the warm start too,
        # so a few more times are tried)
        t = t_opt or 1.0
        loose = _min_time(ctrl, hook.x0, (t, hook.stop_time or 1.0, 0.9 * t, 1.2 * t), warm=exact,
                          rest_tol=rest_tolerance(criteria, ctrl.layout.n_nu),
                          tray_speed_tol=criteria.rest_speed_mps)
        t_rest = loose.time_s if loose else None
    return EstopResult(
        scenario=scenario.name, at_s=float(at_s), speed_mps=hook.speed,
        stop_time_s=hook.stop_time, stop_distance_m=hook.distance, spilled=res.spilled,
        max_cup_slip_m=res.max_cup_slip_m, optimal_stop_time_s=t_opt,
        stop_mpc_ticks=hook.mpc_ticks, optimal_rest_time_s=t_rest,
        model_rest_time_s=hook.model_rest,
    )
