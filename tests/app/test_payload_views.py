"""Every object in the views: the real robot's estimate (each liquid's water driven by its own
container's motion), the twin's per-object reading, and the viser scene (objects at their place
on the tray, a stack on its support, rebuilt when the payload changes)."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.app.bridges.base import BridgeReading
from sloshless.app.bridges.sim import SimBridge
from sloshless.app.runtime import Runtime
from sloshless.app.schemas import WAITER_PAYLOAD
from sloshless.app.settings import Settings
from sloshless.app.telemetry import TelemetryBuilder
from sloshless.app.viewer import Viewer
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload
from sloshless.sims.loop import Scene
from tests.app.fakes import FakeBridge
from tests.app.helpers import wait_for

WAITER = Payload.model_validate(WAITER_PAYLOAD)
TWO_CUPS = Payload.model_validate([
    {"name": "left", "radius": 0.035, "height": 0.10, "mass": 0.05, "friction": 0.5,
     "position": [0.0, 0.06], "fill_height": 0.07},
    {"name": "right", "radius": 0.035, "height": 0.10, "mass": 0.05, "friction": 0.5,
     "position": [0.0, -0.06], "fill_height": 0.07}])


def _spin(builder: TelemetryBuilder, seconds: float = 0.6, dt: float = 0.01) -> None:
    """The base turns in place, spinning up to 1 rad/s in 0.25 s (joints only, as a real
    robot reports)."""
    yaw = 0.0
    for k in range(int(round(seconds / dt))):
        t = k * dt
        omega = min(1.0, 4.0 * t)
        s = RobotState(t, np.array([0.0, 0.0, yaw]), np.array([0.0, omega]),
                       np.array(kin.HOME_Q), np.zeros(6))
        builder.observe(BridgeReading(s))
        yaw += omega * dt


def test_estimated_water_of_each_container_follows_its_own_motion() -> None:
    builder = TelemetryBuilder(RobotModel(), TWO_CUPS)
    _spin(builder)
    left, right = builder._objects
    assert (left.name, right.name) == ("left", "right")
    for o in (left, right):
        assert not o.observed and o.slip_m is None
        assert 0.0 < o.water.spill_margin < 0.95  # the turn sloshes both
    # 12 cm apart at 0.55-0.6 m from the turning axis: each sees its own acceleration, so the
    # water rises in different directions (the same motion would give the same azimuth).
    assert abs(left.water.rise_azimuth_deg - right.water.rise_azimuth_deg) > 5.0
    # at rest again after a reset, calm
    builder.reset()
    s = RobotState(0.0, np.zeros(3), np.zeros(2), np.array(kin.HOME_Q), np.zeros(6))
    _, water = builder.observe(BridgeReading(s))
    assert water.spill_margin == pytest.approx(1.0)
    assert [o.water.spill_margin for o in builder._objects] == pytest.approx([1.0, 1.0])


def test_estimate_places_the_stack_on_its_support_and_keeps_the_first_water() -> None:
    builder = TelemetryBuilder(RobotModel(), WAITER)
    s = RobotState(0.0, np.zeros(3), np.zeros(2), np.array(kin.HOME_Q), np.zeros(6))
    tray, water = builder.observe(BridgeReading(s))
    by = {o.name: o for o in builder._objects}
    assert list(by) == ["left", "bottle", "saucer", "espresso"]
    assert np.asarray(by["espresso"].position) - np.asarray(by["saucer"].position) == \
        pytest.approx([0.0, 0.0, 0.012], abs=1e-6)  # the tray is level at home
    assert by["bottle"].water is None and by["saucer"].water is None
    assert by["left"].water is not None and by["espresso"].water is not None
    assert water is not None and water.spill_margin == by["left"].water.spill_margin
    builder.set_payload(Payload.model_validate([WAITER_PAYLOAD[1]]))  # a bottle first: no water
    _, water = builder.observe(BridgeReading(s))
    assert water is None and [o.name for o in builder._objects] == ["bottle"]


def test_the_twin_reports_every_object_by_name_and_shape() -> None:
    bridge = SimBridge(RobotModel(), WAITER)
    bridge.connect()
    try:
        for _ in range(20):
            bridge.send(Command.zero())
            bridge.advance()
        reading = bridge.read()
    finally:
        bridge.close()
    objs = {o.name: o for o in reading.objects}
    assert list(objs) == ["left", "bottle", "saucer", "espresso"]
    assert all(o.observed and o.shape == "cylinder" and not o.fell for o in objs.values())
    assert objs["espresso"].position[2] - objs["saucer"].position[2] == \
        pytest.approx(0.012, abs=2e-3)
    assert objs["left"].water.spill_margin > 0.95 and objs["bottle"].water is None
    assert np.linalg.norm(objs["left"].water.normal) == pytest.approx(1.0)
    assert reading.cup.position == pytest.approx(objs["left"].position)


def test_the_viewer_draws_every_object_and_rebuilds_on_a_new_payload() -> None:
    settings = Settings(viser_port=0)
    rt = Runtime(settings, FakeBridge(), scene=Scene.of(WAITER))
    rt.start(warm_controller=False)
    viewer = Viewer(rt, settings)
    try:
        viewer.start()
        wait_for(lambda: viewer.health().measured_hz > 0)
        scene = viewer.scene
        assert [n.obj.name for n in scene.objects] == ["left", "bottle", "saucer", "espresso"]
        assert [n.surface is not None for n in scene.objects] == [True, False, False, True]
        frame = rt.latest_frame()
        p_tray = np.asarray(frame.tray.position)
        by = {n.obj.name: np.asarray(n.frame.position) for n in scene.objects}
        assert by["espresso"] - by["saucer"] == pytest.approx([0, 0, 0.012], abs=1e-6)
        assert by["left"] - p_tray == pytest.approx([-0.09, 0.06, 0.0], abs=1e-3)
        rt.set_payload(TWO_CUPS)
        wait_for(lambda: [n.obj.name for n in viewer.scene.objects] == ["left", "right"])
    finally:
        viewer.stop()
        rt.stop()
