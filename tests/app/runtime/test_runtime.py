"""The runtime's control loop without HTTP: braking, failures, watchdog reaction, shutdown."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sloshless.app.runtime import Runtime
from sloshless.app.schemas import GoalRequest
from sloshless.app.settings import Settings
from sloshless.controller import registry
from sloshless.controller.interface import Command, ControllerInfo
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for


class ConstController:
    """Commands a constant twist; optionally fails in set_goal or step."""

    name = "const"
    mode = "ok"

    build_s = 0.0  # how long its construction takes (an NMPC compiling its problem)

    def __init__(self, robot, cup, config=None) -> None:
        if self.mode == "broken":
            raise RuntimeError("gcc failed")
        time.sleep(self.build_s)
        self.goal = None
        self._info = ControllerInfo()

    def set_goal(self, goal, state) -> None:
        if goal is not None and self.mode == "unreachable":
            raise ValueError("no inverse kinematics solution")
        self.goal = goal

    def step(self, state) -> Command:
        if self.goal is None:
            self._info = ControllerInfo(status="idle")
            return Command.zero()
        if self.mode == "raise":
            raise RuntimeError("QP blew up")
        if self.mode == "nan":
            return Command(float("nan"), 0.0, np.zeros(6))
        self._info = ControllerInfo(status="failed" if self.mode == "failed" else "ok",
                                    message="infeasible QP" if self.mode == "failed" else "")
        return Command(0.5, 0.2, np.full(6, 0.3))

    @property
    def info(self) -> ControllerInfo:
        return self._info


@pytest.fixture
def runtime(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setitem(registry.CONTROLLERS, "const",
                        "tests.app.runtime.test_runtime:ConstController")
    monkeypatch.setattr(ConstController, "mode", "ok")
    bridge = FakeBridge()
    rt = Runtime(Settings(viewer=False, controller="const"), bridge)
    rt.start(warm_controller=False)
    yield rt
    rt.stop()


def _goal(rt: Runtime):
    return rt.submit_goal(GoalRequest(position=near_goal(0.4)))


def test_estop_ramps_commands_down_at_the_braking_limits(runtime: Runtime) -> None:
    bridge: FakeBridge = runtime.bridge
    _goal(runtime)
    wait_for(lambda: bridge.cmd.v == 0.5)
    n = len(bridge.sent)
    runtime.estop()
    wait_for(lambda: bridge.cmd.v == 0.0 and not np.any(bridge.cmd.dq))
    after = bridge.sent[n - 1:]
    b, dt = runtime.settings.brake, runtime.settings.control_period_s
    v = np.array([c.v for c in after])
    w = np.array([c.omega for c in after])
    dq = np.array([np.abs(c.dq).max() for c in after])
    assert (np.diff(v) <= 1e-12).all() and (-np.diff(v) <= b.base_linear_mps2 * dt + 1e-9).all()
    assert (-np.diff(w) <= b.base_angular_radps2 * dt + 1e-9).all()
    assert (-np.diff(dq) <= b.arm_radps2 * dt + 1e-9).all()
    assert (v[1:-1] > 0).sum() >= 10  # it braked over many ticks, not in one
    n = len(bridge.sent)
    wait_for(lambda: len(bridge.sent) > n + 5)
    assert all(c.v == 0.0 and not np.any(c.dq) for c in bridge.sent[n:])  # then it holds


def test_estop_stops_every_axis_together_without_reversing(runtime: Runtime) -> None:
    """Proportional braking: the tray decelerates along its own velocity (the cup sees no
    sideways jerk from one axis stopping before another), and no axis ever reverses."""
    bridge: FakeBridge = runtime.bridge
    _goal(runtime)
    wait_for(lambda: bridge.cmd.v == 0.5)
    n = len(bridge.sent)
    runtime.estop()
    wait_for(lambda: bridge.cmd.v == 0.0 and bridge.cmd.omega == 0.0 and not np.any(bridge.cmd.dq))
    nu = np.array([[c.v, c.omega, *c.dq] for c in bridge.sent[n - 1:]])
    assert (nu >= 0.0).all()  # all started positive: none reversed
    stopped = [int(np.argmax(np.abs(nu[:, i]) < 0.01 * nu[0, i])) for i in range(8)]
    assert max(stopped) - min(stopped) <= 5, stopped
    braking = nu[:, 0] > 0.1 * nu[0, 0]  # until the last tenth, where the jerk limits land it
    ratio = nu[braking, 0] / nu[braking, 2]  # v / dq1 stays near its start value
    assert np.allclose(ratio, ratio[0], rtol=0.1)


@pytest.mark.parametrize("mode, reason", [("raise", "solver"), ("failed", "solver"),
                                          ("nan", "solver"), ("unreachable", "unreachable")])
def test_controller_failures_fail_the_goal(runtime: Runtime, mode: str, reason: str) -> None:
    ConstController.mode = mode
    rec = _goal(runtime)
    wait_for(lambda: runtime.goals.get(rec.id).status == "failed")
    got = runtime.goals.get(rec.id)
    assert got.reason == reason and got.message
    assert runtime.running
    wait_for(lambda: not np.any(np.isnan([runtime.bridge.cmd.v])))


def test_a_goal_is_answered_at_once_and_waits_pending_while_its_controller_builds(
        runtime: Runtime, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ConstController, "build_s", 1.5)
    t0 = time.perf_counter()
    rec = _goal(runtime)
    answered_s = time.perf_counter() - t0
    assert answered_s < 0.5 and rec.status == "pending"  # the build is not the request's
    ticks = runtime.stats.count
    wait_for(lambda: runtime.latest_frame().controller.preparing == "const")
    frame = runtime.latest_frame()
    assert frame.goal.id == rec.id and frame.goal.status == "pending"
    assert frame.controller.preparing_step == "build" and frame.controller.preparing_s >= 0.0
    later = wait_for(lambda: ((f := runtime.latest_frame()).controller.preparing_s or -1.0)
                     > frame.controller.preparing_s and f)  # how long it has waited, so far
    assert later.controller.preparing_step == "build" and later.goal.status == "pending"
    wait_for(lambda: runtime.goals.get(rec.id).status == "active", timeout=10)
    assert runtime.stats.count - ticks > 50  # the loop ran on while it was built
    assert runtime.latest_frame().controller.preparing is None
    assert runtime.latest_frame().controller.preparing_step is None


def test_a_controller_that_fails_to_build_fails_its_goal(runtime: Runtime) -> None:
    ConstController.mode = "broken"
    rec = _goal(runtime)
    assert rec.status == "pending"
    wait_for(lambda: runtime.goals.get(rec.id).status == "failed")
    got = runtime.goals.get(rec.id)
    assert got.reason == "solver" and "gcc failed" in got.message
    assert runtime.running


def test_stop_brakes_then_joins_and_closes(runtime: Runtime) -> None:
    bridge: FakeBridge = runtime.bridge
    rec = _goal(runtime)
    wait_for(lambda: bridge.cmd.v == 0.5)
    runtime.stop()
    assert not runtime.running and bridge.closed
    assert bridge.cmd.v == 0.0 and not np.any(bridge.cmd.dq)
    assert runtime.goals.get(rec.id).status == "aborted"
    assert bridge.stops >= 1
    runtime.stop()  # idempotent


def test_tick_lateness_is_measured(runtime: Runtime) -> None:
    wait_for(lambda: runtime.stats.count > 20)
    h = runtime.health()
    assert h.loop.running and h.loop.ticks > 20 and h.loop.measured_hz > 0
    assert h.loop.late_ms_max >= h.loop.late_ms_p95 >= 0.0


def test_requests_need_a_running_loop() -> None:
    from sloshless.app.errors import UnavailableError

    rt = Runtime(Settings(viewer=False), FakeBridge())
    with pytest.raises(UnavailableError):
        rt.submit_goal(GoalRequest(position=near_goal()))


@pytest.mark.slow
def test_reset_starts_the_scenarios_obstacles_over_and_rebases_the_added_ones() -> None:
    """After a reset the clock restarts at 0: the scenario's own obstacles start their motions
    over (their launch_t is scenario time); one added while running keeps where it is and how it
    moves (a thrown ball that landed lies where it landed, a pending throw keeps its delay), and
    one the robot, back at its start, would be inside is removed and named."""
    from sloshless.controller.obstacles import Obstacle
    from sloshless.sims.loop import Scene

    thrown = Obstacle(name="thrown", shape="sphere", radius=0.11, position=(1.0, -2.0, 0.6),
                      velocity=(0.0, 2.67, 3.68), ballistic=True, launch_t=0.2)
    rt = Runtime(Settings(viewer=False), FakeBridge(), scene=Scene.of().with_obstacles((thrown,)))
    rt.start(warm_controller=False)
    try:
        late = thrown.model_copy(update={"name": "late", "launch_t": 30.0})
        ball = thrown.model_copy(update={"name": "ball", "launch_t": 0.0})
        walker = Obstacle(name="walker", shape="cylinder", radius=0.5, height=1.8,
                          position=(-1.8, 0.0, 0.0), velocity=(0.5, 0.0, 0.0))
        for ob in (late, ball, walker):
            rt.add_obstacle(ob)
        wait_for(lambda: rt.obstacles_response().t > 3.0, timeout=30)  # the ball has landed
        before = {o.name: o for o in rt.scene.obstacles}
        landed_at = before["ball"].position_at(rt.obstacles_response().t)
        reply = rt.reset()
        now = {o.name: o for o in rt.scene.obstacles}
        assert reply.t == 0.0
        assert now["thrown"] == thrown  # the scenario's own: thrown again at 0.2 s
        ball_now = now["ball"]
        assert ball_now.velocity is None and not ball_now.ballistic
        assert ball_now.position_at(0.0) == pytest.approx(landed_at, abs=1e-6)
        t_reset = before["late"].launch_t - now["late"].launch_t  # the clock went back by it
        assert 3.0 < t_reset < before["late"].launch_t and now["late"].launch_t > 0
        # the walker, walking at the base from behind, stands on the robot's start (3 to 5 s)
        assert reply.obstacles_removed == ["walker"] and "walker" not in now
    finally:
        rt.stop()
