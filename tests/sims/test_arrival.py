"""The NMPC's arrival on the twin: once the tray is at the goal the robot comes to rest there
(the arrival weights, WeightsConfig.arrival_velocity_time / arrival_pose_time), and a goal's
heading change is taken up partly by the arm (GuidanceConfig.shoulder_turn, arm_turn)."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.sims import runner
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir

pytestmark = pytest.mark.slow


class _FirstWithin:
    """Loop hook: when the tray first came within ``radius_m`` of the first goal (twin time)."""

    def __init__(self, goal: np.ndarray, radius_m: float) -> None:
        self.goal, self.radius, self.t = goal, radius_m, None

    def __call__(self, obs, controller, twin) -> None:
        if self.t is None and np.linalg.norm(obs.p_world_tray - self.goal) < self.radius:
            self.t = obs.t


def _scenario(name: str, **nmpc):
    sc = load_scenario(scenarios_dir() / f"{name}.yaml")
    cfg = {"solver": {"time_budget_ms": None}, **nmpc}  # the controller's own time, not the VM's
    return sc.model_copy(update={"controller_config": cfg})


@pytest.mark.parametrize("name", ["straight-2m", "goal-side"])
def test_the_robot_comes_to_rest_at_the_goal_without_ringing(name: str) -> None:
    """Within 1 cm of the goal to counted reached (within 1 cm, level, at rest) in under 0.2 s.
    straight-2m: before the arrival weights (and position_goal 40) the plan overshot 5 mm and
    rang about the goal for 0.35 s; goal-side: with the arm's velocity weights at 3 times their
    transport value at the goal (velocity_goal_scale, 5 now) the joints brought the tray back
    from a 1.3 mm overshoot at up to 2.7 cm/s, above the rest speed, for 0.27 s."""
    sc = _scenario(name)
    hook = _FirstWithin(np.asarray(sc.goals[0].position), 0.01)
    r = run_scenario(sc, hooks=[hook])
    g = r.goals[0]
    assert g.reached and not r.spilled and hook.t is not None
    assert g.time_s - hook.t < 0.2
    assert g.pos_err_m < 0.005 and g.tilt_deg < 0.5


def test_the_robot_holds_still_once_inside_the_goal(monkeypatch) -> None:
    """goal-behind (the base reverses onto its placement): within 1 cm of the goal to counted
    reached in under 0.15 s, and held there, the tray creeps onto the goal (3 s on). Without
    the hold (weights.hold_scale 1) the base overshot its placement and reversed at 5-9 cm/s
    to pull the tray's last 8 mm back, above the rest speed, for 0.28 s; with the hold's
    weights multiplied onto the arrival's growth (300 x 121) the held tray drifted 10 mm off
    the goal in 7 s."""
    monkeypatch.setattr(runner, "HOLD_AFTER_S", 3.0)
    sc = _scenario("goal-behind")
    goal = np.asarray(sc.goals[0].position)
    hook = _FirstWithin(goal, 0.01)
    last: list[float] = []
    r = run_scenario(sc, hooks=[hook, lambda obs, c, t: last.append(
        float(np.linalg.norm(obs.p_world_tray - goal)))])
    g = r.goals[0]
    assert g.reached and not r.spilled and hook.t is not None
    assert g.time_s - hook.t < 0.15
    assert g.pos_err_m < 0.01 and g.tilt_deg < 1.5
    assert last[-1] < min(g.pos_err_m, 0.002)


def test_the_arm_takes_part_of_the_turn_on_the_twin() -> None:
    """two-cups (a goal 1.8 m away facing left): with the arm turning the tray part of the way
    the goal is reached sooner than with the base turning all of it (1.74 s against 1.88 s, by
    more than 0.1 s: the arm's goal velocity weights at 5 settle the base's own turn quicker too),
    nothing spilled, neither cup slid."""
    turned = run_scenario(_scenario("two-cups"))
    fixed = run_scenario(_scenario("two-cups", guidance={"shoulder_turn": 0.0, "arm_turn": 0.0}))
    assert turned.all_reached and fixed.all_reached
    assert not turned.spilled and turned.max_cup_slip_m < 0.002
    assert turned.goals[0].time_s < fixed.goals[0].time_s - 0.1
