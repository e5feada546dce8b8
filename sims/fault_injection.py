"""Solver failures injected into NMPC transports on the twin: does the safe stop keep the cup?

:func:`inject_solver_failure` runs a scenario's first goal with ``nmpc`` on the twin, makes every
solve fail from ``fail_at_s`` on (the controller follows its last plan for a few ticks, then its
safe stop takes over) and watches the robot stop: whether the water spilled, the cup slid or fell,
and whether the robot came to rest within ``watch_s``. ``sloshless bench fallback`` sweeps the
failure time over the shipped scenarios.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.kinematics import RobotModel, default_model
from controller.nmpc import NmpcController, SolverFailedError
from sims.runner import at_rest, controller_config_for
from sims.scenario import Scenario
from sims.twin import Twin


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


def _fail(*args, **kwargs):
    raise SolverFailedError("injected", 0, 0.0)


def inject_solver_failure(scenario: Scenario, fail_at_s: float, *, watch_s: float = 4.0,
                          robot: RobotModel | None = None) -> FallbackResult:
    """Run ``scenario``'s first goal with ``nmpc``; every solve fails from ``fail_at_s`` (s).

    Raises:
        ValueError: ``fail_at_s`` or ``watch_s`` negative or not finite, or a scenario the twin
            refuses.
    """
    if not (np.isfinite(fail_at_s) and fail_at_s >= 0 and np.isfinite(watch_s) and watch_s > 0):
        raise ValueError("fail_at_s must be >= 0 and watch_s > 0 (finite, seconds)")
    robot = robot or default_model()
    cfg = dict(controller_config_for(scenario, "nmpc") or {})
    cfg["solver"] = {**cfg.get("solver", {}), "time_budget_ms": None}  # only the injected fault
    ctrl = NmpcController(robot, scenario.cup, cfg)
    with Twin(robot, scenario.cup, scenario.twin) as twin:
        b = scenario.robot.base
        twin.reset((b.x, b.y, b.yaw), scenario.robot.q)
        ctrl.set_goal(scenario.goals[0].to_goal(), twin.state())
        dt = twin.config.control_dt
        for _ in range(int(round(fail_at_s / dt))):
            twin.apply(ctrl.step(twin.state()))
            twin.step()
        tel = twin.telemetry()
        speed, tilt = float(tel.tray_speed_mps), float(tel.tray_tilt_deg)
        ctrl.solver.solve = _fail
        stop_time = None
        for k in range(int(round(watch_s / dt))):
            twin.apply(ctrl.step(twin.state()))
            twin.step()
            tel = twin.telemetry()
            if stop_time is None and at_rest(tel):
                stop_time = (k + 1) * dt
            if tel.cup_fell:
                break
        m = twin.metrics()
        return FallbackResult(
            scenario=scenario.name, fail_at_s=float(fail_at_s), tray_speed_mps=speed,
            tray_tilt_deg=tilt, stopped=stop_time is not None, stop_time_s=stop_time,
            spilled=bool(m.spilled), cup_fell=bool(m.cup_fell),
            max_cup_slip_m=float(m.max_cup_slip_m), min_spill_margin=float(m.min_spill_margin),
            final_tilt_deg=float(tel.tray_tilt_deg),
        )
