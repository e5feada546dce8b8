"""Solver failures injected into NMPC transports on the twin: does the safe stop keep the cup?

:func:`inject_solver_failure` runs a scenario's first goal with ``nmpc`` on the twin through the
runner's closed loop (:func:`sims.runner.run_scenario`, a loop hook injecting the fault), makes
every solve fail from ``fail_at_s`` on (the controller follows its last plan for a few ticks, then
its safe stop takes over) and watches the robot stop: whether the water spilled, an object slid
or fell, and whether the robot came to rest within ``watch_s``. ``sloshless bench fallback``
sweeps the failure time over the shipped scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sloshless.controller.interface import Controller
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.nmpc import SolverFailedError
from sloshless.sims.loop import ReachCriteria, Scene, TrayObservation, at_rest, build_controller
from sloshless.sims.runner import LoopHook, RunResult, run_scenario
from sloshless.sims.scenario import Scenario


@dataclass(frozen=True)
class FallbackResult:
    """One injected failure.

    Attributes:
        scenario: scenario name.
        fail_at_s: when the solver started failing, s after the goal was given.
        tray_speed_mps: the tray's speed then, m/s.
        tray_tilt_deg: the tray's tilt then, deg.
        stopped: the robot came to rest within the watch time.
        stop_time_s: from the failure to rest, s (None if it did not stop).
        spilled: water left the cup (over the whole run).
        cup_fell: the cup fell over or off the tray.
        max_cup_slip_m: largest slide of the cup on the tray, m.
        min_spill_margin: lowest spill margin (1 calm, <= 0 spilled).
        final_tilt_deg: the tray's tilt at the end, deg.
    """

    scenario: str
    fail_at_s: float
    tray_speed_mps: float
    tray_tilt_deg: float
    stopped: bool
    stop_time_s: float | None
    spilled: bool
    cup_fell: bool
    max_cup_slip_m: float
    min_spill_margin: float
    final_tilt_deg: float

    @property
    def safe(self) -> bool:
        """Stopped with the water in, the cup upright and slid by at most 5 mm."""
        return (self.stopped and not self.spilled and not self.cup_fell
                and self.max_cup_slip_m <= 0.005)


def _fail(w, x0, P, x_bounds) -> None:
    """A solver observer that fails every solve (:meth:`RtiSolver.observe`)."""
    raise SolverFailedError("injected", 0, 0.0)


class _InjectFailure:
    """Loop hook: from ``fail_at_s`` on every solve fails; then watches the robot come to rest."""

    def __init__(self, fail_at_s: float, criteria: ReachCriteria) -> None:
        self.fail_at_s = fail_at_s
        self.criteria = criteria
        self.t_fail: float | None = None
        self.speed = self.tilt = self.final_tilt = 0.0
        self.stop_time: float | None = None

    def __call__(self, obs: TrayObservation, controller, twin) -> None:
        if self.t_fail is None:
            if obs.t < self.fail_at_s - 1e-9:
                return
            tel = twin.telemetry()
            self.speed, self.tilt = float(tel.tray_speed_mps), float(tel.tray_tilt_deg)
            controller.solver.observe(_fail)
            self.t_fail = obs.t
            return
        if self.stop_time is None and at_rest(obs, self.criteria):
            self.stop_time = obs.t - self.t_fail
        self.final_tilt = obs.tray_tilt_deg


def inject_solver_failure(scenario: Scenario, fail_at_s: float, *, watch_s: float = 4.0,
                          robot: RobotModel | None = None) -> FallbackResult:
    """Run ``scenario``'s first goal with ``nmpc`` through the runner's loop; every solve fails
    from ``fail_at_s`` (s) on, and the robot is watched for ``watch_s`` (s) more.

    Raises:
        ValueError: ``fail_at_s`` or ``watch_s`` negative or not finite, or a scenario the twin
            refuses.
    """
    check_injection_times(fail_at_s, watch_s, "fail_at_s")
    criteria = ReachCriteria()
    hook = _InjectFailure(float(fail_at_s), criteria)
    res, _ = run_first_goal(scenario, fail_at_s + watch_s, hook, criteria, robot)
    return FallbackResult(
        scenario=scenario.name, fail_at_s=float(fail_at_s), tray_speed_mps=hook.speed,
        tray_tilt_deg=hook.tilt, stopped=hook.stop_time is not None, stop_time_s=hook.stop_time,
        spilled=res.spilled, cup_fell=res.cup_fell, max_cup_slip_m=res.max_cup_slip_m,
        min_spill_margin=res.min_spill_margin, final_tilt_deg=hook.final_tilt,
    )


def check_injection_times(at_s: float, watch_s: float, name: str) -> None:
    """Refuse an injection time ``at_s`` (s, called ``name`` in the message) below 0 or a watch
    time ``watch_s`` (s) not above 0, or either not finite.

    Raises:
        ValueError: naming ``name`` and ``watch_s``.
    """
    if not (np.isfinite(at_s) and at_s >= 0 and np.isfinite(watch_s) and watch_s > 0):
        raise ValueError(f"{name} must be >= 0 and watch_s > 0 (finite, seconds)")


def run_first_goal(scenario: Scenario, duration_s: float, hook: LoopHook,
                   criteria: ReachCriteria, robot: RobotModel | None = None
                   ) -> tuple[RunResult, Controller]:
    """Run ``scenario``'s first goal with ``nmpc`` for ``duration_s`` (s) through the runner's
    loop with ``hook``, the NMPC built from the scenario's scene without its wall-clock time
    budget (so a run depends on the injected event only, not on the machine's load). The
    injection benches (solver failure, e-stop) share it.

    Returns:
        The run's result and the controller that ran (for an offline solve from its model).
    """
    robot = robot or default_model()
    duration = float(duration_s)
    goal = scenario.goals[0].model_copy(update={"timeout": duration + 1.0})
    run = scenario.model_copy(update={"goals": [goal], "duration": duration,
                                      "controller": "nmpc"})
    scene = Scene.from_scenario(scenario)
    cfg = dict(scene.config_for("nmpc") or {})
    cfg["solver"] = {**cfg.get("solver", {}), "time_budget_ms": None}
    ctrl = build_controller("nmpc", robot, scene, cfg)
    res = run_scenario(run, "nmpc", robot=robot, controller=ctrl, criteria=criteria,
                       hooks=[hook])
    return res, ctrl
