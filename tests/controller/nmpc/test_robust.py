"""The NMPC on a late state (latency compensation) and its robust (worst-case) mode."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal
from sloshless.controller.nmpc import NmpcController
from sloshless.controller.payload import Payload

from .plant import KinematicPlant

NO_BUDGET = {"solver": {"time_budget_ms": None}}


def _closed_loop(ctrl, robot, cup, model, home_q, age_ticks: int, seconds: float = 1.5):
    """Tray path of a transport 0.3 m ahead when the controller sees the state ``age_ticks``
    control periods old."""
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    p0, _ = robot.frame_pose([0, 0, 0], home_q)
    ctrl.reset()
    ctrl.set_goal(Goal((p0[0] + 0.3, p0[1], p0[2]), 0.0), plant.state())
    states, path = [plant.state()], []
    for _ in range(int(round(seconds / plant.dt))):
        seen = states[max(0, len(states) - 1 - age_ticks)]
        plant.apply(ctrl.step(seen))
        states.append(plant.state())
        path.append(plant.tray()[0])
    return np.array(path)


@pytest.mark.slow
def test_a_known_latency_is_compensated(robot, cup, model, home_q):
    exact = _closed_loop(NmpcController(robot, cup, NO_BUDGET), robot, cup, model, home_q, 0)
    late = _closed_loop(NmpcController(robot, cup, NO_BUDGET), robot, cup, model, home_q, 4)
    comp = _closed_loop(NmpcController(robot, cup, {**NO_BUDGET, "latency_s": 0.04}),
                        robot, cup, model, home_q, 4)
    assert np.linalg.norm(exact[-1] - exact[0]) > 0.2  # it moved
    err_late = np.max(np.linalg.norm(late - exact, axis=1))
    err_comp = np.max(np.linalg.norm(comp - exact, axis=1))
    assert err_comp < 0.25 * err_late and err_comp < 2e-3


@pytest.mark.slow
def test_robust_mode_plans_with_the_worst_case(robot, cup):
    c = NmpcController(robot, cup, {**NO_BUDGET, "robust": {"friction": 0.3}})
    assert c.friction_scale == pytest.approx(0.7)
    assert c.payload == c.model_payload == Payload.from_cup(cup)
    from sloshless.controller.nmpc.controller import _worst_case

    full = _worst_case(Payload.from_cup(cup), 0.01).objects[0]
    assert full.fill_height == pytest.approx(cup.fill_height + 0.01)
    brim = _worst_case(Payload.from_cup(cup), 0.05).objects[0]
    assert brim.fill_height == pytest.approx(cup.height - 0.002)
    with pytest.raises(ValueError, match="robust.friction"):
        NmpcController(robot, cup, {"robust": {"friction": 1.0}})
