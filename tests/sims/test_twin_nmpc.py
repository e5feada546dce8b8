"""The NMPC on the pybullet twin: a transport, and a solver failure in the middle of one.

The twin simulates the robot's actuators, the free cup on the tray (friction, sliding, tipping)
and the water; these are the closed-loop integration checks the NumPy plant cannot give."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.interface import Goal
from sloshless.controller.nmpc import NmpcController, SolverFailedError

pytest.importorskip("pybullet")
from sloshless.sims.twin import Twin  # noqa: E402

pytestmark = pytest.mark.slow


def _loop(twin, ctrl, seconds, on_step=None):
    tels = []
    for k in range(int(round(seconds / twin.config.control_dt))):
        if on_step is not None:
            on_step(k)
        twin.apply(ctrl.step(twin.state()))
        twin.step()
        ctrl.prepare()  # as the project's loop does once the command is out
        tels.append(twin.telemetry())
    return tels


def test_failure_mid_transport_on_the_twin(robot, cup, home_q, monkeypatch):
    ctrl = NmpcController(robot, cup, {"solver": {"time_budget_ms": None}})
    with Twin(robot, cup) as twin:
        twin.reset((0.0, 0.0, 0.0), home_q)
        p0 = twin.telemetry().p_world_tray
        goal = Goal((p0[0] + 1.5, p0[1], p0[2]), 0.0)
        ctrl.set_goal(goal, twin.state())
        tels = _loop(twin, ctrl, 1.0)
        assert tels[-1].base_v > 0.3  # under way when the solver breaks

        def broken(*args, **kwargs):
            raise SolverFailedError("injected", 0, 0.0)

        monkeypatch.setattr(ctrl.solver, "solve", broken)  # in either phase of a tick
        monkeypatch.setattr(ctrl.solver, "feedback", broken)
        tels = _loop(twin, ctrl, 3.5)
        assert ctrl.info.status == "fallback" and "injected" in ctrl.info.message
        last = tels[-1]
        assert abs(last.base_v) < 0.01 and abs(last.base_omega) < 0.02  # stopped
        assert float(np.max(np.abs(last.dq))) < 0.02
        m = twin.metrics()
        assert not m.cup_fell and m.max_cup_slip_m < 0.005 and not m.spilled
        # the solver comes back: the transport completes
        monkeypatch.undo()
        tels = _loop(twin, ctrl, 5.0)
        assert ctrl.info.status == "ok"
        assert np.linalg.norm(tels[-1].p_world_tray - goal.position) < 0.01
        m = twin.metrics()
        assert not m.cup_fell and m.max_cup_slip_m < 0.005 and not m.spilled


def test_failure_on_a_slippery_tray_levels_it_and_keeps_the_cup(robot, monkeypatch):
    """low-friction (contact friction 0.15): the NMPC tilts the tray ~10 degrees into the turn,
    steeper than the friction angle, so braking with the tray frozen at that tilt slid the cup
    off even at 0.3 m/s. The fallback levels the tray while it brakes."""
    from sloshless.sims.loop import Scene, build_controller
    from sloshless.sims.scenario import load_scenario, scenarios_dir

    sc = load_scenario(scenarios_dir() / "low-friction.yaml")
    scene = Scene.from_scenario(sc)
    ctrl = build_controller("nmpc", robot, scene, {"solver": {"time_budget_ms": None}})
    with Twin(robot, sc.payload, sc.twin) as twin:
        b = sc.robot.base
        twin.reset((b.x, b.y, b.yaw), sc.robot.q)
        ctrl.set_goal(sc.goals[0].to_goal(), twin.state())
        _loop(twin, ctrl, 2.0)

        def broken(*args, **kwargs):
            raise SolverFailedError("injected", 0, 0.0)

        monkeypatch.setattr(ctrl.solver, "solve", broken)  # in either phase of a tick
        monkeypatch.setattr(ctrl.solver, "feedback", broken)
        tels = _loop(twin, ctrl, 3.0)
        last = tels[-1]
        assert ctrl.info.status == "fallback"
        assert abs(last.base_v) < 0.01 and float(np.max(np.abs(last.dq))) < 0.02  # stopped
        assert last.tray_tilt_deg < 1.0  # level
        m = twin.metrics()
        assert not m.cup_fell and m.max_cup_slip_m < 0.005 and not m.spilled
