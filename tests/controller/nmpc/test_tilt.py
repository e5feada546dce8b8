"""A goal a level tray could not take at speed is taken by tilting the tray into the acceleration.

A slippery tray (mu = 0.2): held level, the cup slides once the tray accelerates beyond
mu g = 1.96 m/s^2. With the base's planning limits raised, the NMPC carries the cup 1 m in about
two seconds, accelerating harder than that and tilting the tray forward (into the acceleration)
so that the specific force stays inside the friction cone; the cup's contact margins hold all the
way where those of a level tray at the same acceleration would not."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import nonprehensile
from sloshless.controller.cup import GRAVITY
from sloshless.controller.interface import Goal
from sloshless.controller.nmpc import NmpcController

from .plant import KinematicPlant, run

MU = 0.2


@pytest.mark.slow
def test_tilting_takes_what_a_level_tray_cannot(robot, cup, home_q):
    cfg = {
        "guidance": {"direct_radius": 3.0, "direct_yaw": 1.0},
        "limits": {
            "velocity": [2.0, 1.5, 0.63, 0.63, 0.63, 0.84, 0.84, 0.84],
            "acceleration": [6, 6, 4, 4, 4, 4, 4, 4],
            "jerk": [60] * 8,
        },
        "solver": {"time_budget_ms": None},
    }
    c = NmpcController(robot, cup.model_copy(update={"friction": MU}), cfg)
    plant = KinematicPlant(robot, cup, c.model, [0, 0, 0], home_q, friction=MU)
    p0, _ = robot.frame_pose([0, 0, 0], home_q)
    goal = Goal((p0[0] + 1.0, p0[1], p0[2]), 0.0)
    c.set_goal(goal, plant.state())
    p_tray, tilt_fwd = [], []

    def record(k, ctrl):
        p, R = plant.tray()
        p_tray.append(p)
        tilt_fwd.append(np.arctan2(R[0, 2], R[2, 2]))  # tray normal leaning towards +x

    run(c, plant, 4.0, record)
    p_tray = np.array(p_tray)
    a_x = np.diff(p_tray[:, 0], 2) / plant.dt**2
    k = int(np.argmax(a_x))
    level_limit = MU * GRAVITY
    assert a_x[k] > 1.15 * level_limit  # harder than a level tray may accelerate
    assert np.degrees(tilt_fwd[k + 1]) > 2.0  # ... because the tray leans into it
    # a level tray under the same acceleration would let the cup slide
    cup_mu = cup.model_copy(update={"friction": MU})
    level = nonprehensile.contact_margins(np.array([a_x[k], 0.0, GRAVITY]), cup_mu)
    assert level.slip < 0
    # the real (tilted) motion kept the cup in place and the water in the cup
    assert np.array(plant.margins).min() > 0
    assert not plant.water.spilled
    assert np.linalg.norm(plant.tray()[0] - goal.position) < 0.01
