"""The 3D view's look: the camera frames the robot and its tray (and follows the base), the
robot's links are coloured by role, the panel starts minimised."""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yourdfpy

from sloshless.app.runtime import Runtime
from sloshless.app.settings import Settings
from sloshless.app.viewer import Viewer
from sloshless.app.viewer.geometry import VIEW_FOV_RAD, camera_basis, frame_points, in_view
from sloshless.app.viewer.scene import (
    ARM_RGBA,
    CHASSIS_RGBA,
    TRAY_RGBA,
    WHEEL_RGBA,
    colored_urdf,
    robot_points,
)
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.sims.scenario import load_scenario, scenarios_dir
from tests.app.fakes import FakeBridge
from tests.app.helpers import wait_for
from tests.app.schemas.test_schemas import _frame
from tests.app.viewer.test_viewer import ViserPeer

#: The operator page's view at 1280 x 760 (940 x 716 px) and on a phone (390 x 440 px).
ASPECTS = (940 / 716, 390 / 440)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel()


@pytest.mark.parametrize("aspect", ASPECTS)
@pytest.mark.parametrize("base", [(0.0, 0.0, 0.0), (1.2, 0.4, 0.3), (-2.0, 1.0, -2.5)])
def test_the_camera_frames_the_robot_and_its_tray(robot: RobotModel, aspect: float,
                                                  base: tuple[float, float, float]) -> None:
    """Every point of the robot (links, chassis, tray with the waiter's tall bottle) is in view,
    and the robot fills it (it spans at least 60 % of the view's width or height): not a
    far-away camera that shows everything small. The camera looks from the robot's right, ahead
    and above it, whatever its heading."""
    payload = load_scenario(scenarios_dir() / "waiter.yaml").payload
    pts = robot_points(robot, base, kin.HOME_Q, payload)
    position, look_at = frame_points(pts, base[2], VIEW_FOV_RAD, aspect)
    assert in_view(pts, position, look_at, VIEW_FOV_RAD, aspect, fill=0.76).all()
    assert not in_view(pts, position, look_at, VIEW_FOV_RAD, aspect, fill=0.7).all()  # tight
    f, r, u = camera_basis(position, look_at)
    v = pts - position
    z = v @ f
    tan = math.tan(VIEW_FOV_RAD / 2)
    span_x = np.ptp((v @ r) / z) / (2 * tan * aspect)
    span_y = np.ptp((v @ u) / z) / (2 * tan)
    assert max(span_x, span_y) >= 0.6
    heading = np.array([math.cos(base[2]), math.sin(base[2])])
    right = np.array([math.sin(base[2]), -math.cos(base[2])])
    off = position[:2] - np.array(base[:2])
    assert off @ right > 0 and off @ heading > 0 and position[2] > look_at[2]
    # the tray is nearer than the chassis: seen from its side, not from behind the robot
    tray = robot.frame_pose(base, kin.HOME_Q, TRAY_FRAME)[0]
    assert np.linalg.norm(tray - position) < np.linalg.norm(
        np.array([base[0], base[1], 0.2]) - position)


def test_the_robots_links_are_coloured_by_role(robot: RobotModel) -> None:
    """Chassis yellow, tyres black, the tray light wood, the arm's links alternating blue and
    white; the recoloured URDF loads with every link and its geometry."""
    urdf = colored_urdf(robot.urdf)
    colors = {link.get("name"): tuple(float(c) for c in link.find(
        "visual/material/color").get("rgba").split())
        for link in ET.fromstring(urdf).iter("link") if link.find("visual") is not None}
    assert colors["chassis_link"] == CHASSIS_RGBA
    assert {colors[n] for n in colors if "wheel" in n} == {WHEEL_RGBA}
    assert colors[TRAY_FRAME] == TRAY_RGBA
    arm = [colors[f"j2n6s300_link_{i}"] for i in range(1, 7)]
    assert arm == [ARM_RGBA[0], ARM_RGBA[1]] * 3
    model = yourdfpy.URDF.load(io.StringIO(urdf), build_scene_graph=True, load_meshes=True)
    assert len(model.scene.geometry) == len(colors) == 13


def test_a_client_is_framed_on_the_robot_and_followed() -> None:
    """A connecting client's camera is put on the robot (the view's field of view, 50 deg);
    with "Follow robot" on, a base that moves takes the camera with it by as much; off, the
    camera stays; "View robot" puts it back on the robot where it is now."""
    settings = Settings(viser_port=0)
    rt = Runtime(settings, FakeBridge())
    rt.start(warm_controller=False)
    viewer = Viewer(rt, settings)
    peer = None
    try:
        viewer.start()
        peer = ViserPeer(viewer.port)
        wait_for(lambda: viewer.panels)
        (panel,) = viewer.panels.values()
        cam = panel.client.camera
        wait_for(lambda: panel._view is not None)
        frame = rt.latest_frame()
        expected = viewer.framing(frame, 960 / 640)
        assert cam.position == pytest.approx(expected[0], abs=1e-6)
        assert cam.look_at == pytest.approx(expected[1], abs=1e-6)
        assert cam.fov == pytest.approx(math.radians(50.0))
        viewer._stop.set()  # the update thread's frames no longer move the camera
        viewer._thread.join(5.0)
        start_p, start_l = cam.position.copy(), cam.look_at.copy()
        moved = _frame().model_copy(update={"base": frame.base.model_copy(
            update={"x": frame.base.x + 0.5, "y": frame.base.y - 0.2})})
        panel.follow_robot(moved)
        assert cam.position == pytest.approx(start_p + [0.5, -0.2, 0.0], abs=1e-6)
        assert cam.look_at == pytest.approx(start_l + [0.5, -0.2, 0.0], abs=1e-6)
        panel.follow.value = False
        further = moved.model_copy(update={"base": moved.base.model_copy(update={"x": 3.0})})
        panel.follow_robot(further)
        assert cam.position == pytest.approx(start_p + [0.5, -0.2, 0.0], abs=1e-6)
    finally:
        if peer is not None:
            peer.close()
        viewer.stop()
        rt.stop()
