"""The viser view: geometry helpers, and the server's lifecycle on a running runtime."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest

from sloshless.app.runtime import Runtime
from sloshless.app.settings import Settings
from sloshless.app.viewer import Viewer
from sloshless.app.viewer.geometry import floor_hit, margin_color, quat_rotate, quat_z_to, yaw_quat
from tests.app.fakes import FakeBridge
from tests.app.helpers import wait_for


def test_margin_colours_run_blue_yellow_red() -> None:
    assert margin_color(1.0) == (40, 120, 255)
    assert margin_color(0.5) == (255, 200, 0)
    assert margin_color(0.0) == margin_color(-0.3) == (230, 30, 30)
    assert margin_color(2.0) == margin_color(1.0)
    r = [margin_color(m)[0] for m in np.linspace(1.0, 0.5, 6)]
    assert r == sorted(r)


@pytest.mark.parametrize("n", [(0, 0, 1), (0.1, 0, 1), (0, -0.3, 0.9), (1, 1, 0.2), (0, 0, -1)])
def test_quat_z_to_takes_z_to_n(n) -> None:
    n = np.asarray(n, float) / np.linalg.norm(n)
    assert quat_rotate(quat_z_to(n), np.array([0.0, 0.0, 1.0])) == pytest.approx(n, abs=1e-9)


def test_yaw_quat_and_floor_hit() -> None:
    assert quat_rotate(yaw_quat(math.pi / 2), np.array([1.0, 0, 0])) == pytest.approx([0, 1, 0])
    assert floor_hit((0.0, 0.0, 2.0), (1.0, 0.0, -1.0)) == pytest.approx((2.0, 0.0))
    assert floor_hit((0.0, 0.0, 2.0), (1.0, 0.0, 1.0)) is None
    assert floor_hit((0.0, 0.0, 2.0), (1.0, 0.0, 0.0)) is None


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def test_viewer_updates_from_telemetry_and_frees_its_port() -> None:
    settings = Settings(viser_port=0)
    rt = Runtime(settings, FakeBridge())
    rt.start(warm_controller=False)
    viewer = Viewer(rt, settings)
    try:
        viewer.start()
        port = viewer.port
        assert port and not _port_free(port)
        wait_for(lambda: viewer.health().measured_hz > 0)
        h = viewer.health()
        assert h.enabled and h.port == port
        assert len(viewer.history.t) > 0
    finally:
        viewer.stop()
        rt.stop()
    assert wait_for(lambda: _port_free(port), timeout=10)
    assert viewer.port is None


def test_obstacles_are_drawn_where_the_frames_put_them() -> None:
    import viser

    from sloshless.app.schemas import ObstacleFrame
    from sloshless.app.viewer.scene import RobotScene
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.payload import Payload
    from tests.app.schemas.test_schemas import _frame

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = RobotScene(server, RobotModel(), Payload.from_cup(CupConfig()))
        walker = ObstacleFrame(name="walker", shape="cylinder", position=[2.5, 1.4, 0.0],
                               velocity=[0.0, -0.6, 0.0], radius=0.25, height=1.8,
                               clearance_m=1.2)
        ball = ObstacleFrame(name="ball", shape="sphere", position=[1.0, 0.0, 0.8],
                             velocity=[0.0, 2.0, 0.0], radius=0.11, clearance_m=0.4)
        frame = _frame().model_copy(update={"obstacles": [walker, ball]})
        scene.update(frame, None, 0.0)
        assert set(scene.obstacles) == {"walker", "ball"}
        assert tuple(scene.obstacles["walker"].root.position) == pytest.approx((2.5, 1.4, 0.0))
        moved = walker.model_copy(update={"position": [2.5, 0.8, 0.0]})
        scene.update(frame.model_copy(update={"obstacles": [moved]}), None, 0.0)
        assert set(scene.obstacles) == {"walker"}  # the ball is gone
        assert tuple(scene.obstacles["walker"].root.position) == pytest.approx((2.5, 0.8, 0.0))
    finally:
        server.stop()


class ViserPeer:
    """A viser client over viser's own WebSocket protocol (msgpack messages, the version
    subprotocol), as the browser speaks it: connecting builds this client's panel; it sends
    what the browser sends: its camera, the gizmo messages of a drag."""

    def __init__(self, port: int) -> None:
        import threading

        import viser
        from websockets.sync.client import connect

        self.ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                          max_size=None)
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()
        # the browser's first message, its camera: viser counts the client connected then
        self.send("ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=(-1.0, -1.0, 1.5),
                  fov=1.0, near=0.01, far=100.0, image_height=640, image_width=960,
                  look_at=(0.5, 0.0, 0.5), up_direction=(0.0, 0.0, 1.0))

    def _drain(self) -> None:
        try:
            for _ in self.ws:
                pass
        except Exception:
            pass

    def send(self, kind: str, **fields) -> None:
        import msgspec

        self.ws.send(msgspec.msgpack.encode({"type": kind, **fields}))

    def drag(self, node: str, to: tuple[float, float, float]) -> None:
        """Grab the gizmo ``node``, move it to ``to`` (m, world), let go."""
        self.send("TransformControlsDragStartMessage", name=node)
        self.send("TransformControlsUpdateMessage", name=node, wxyz=(1.0, 0.0, 0.0, 0.0),
                  position=to)
        self.send("TransformControlsDragEndMessage", name=node)

    def click_floor(self, x: float, y: float) -> None:
        """A click whose ray goes straight down onto the floor at ``(x, y)`` (m)."""
        self.send("ScenePointerMessage", event_type="click", ray_origin=(x, y, 2.0),
                  ray_direction=(0.0, 0.0, -1.0), screen_pos=((0.5, 0.5),), modifier=None)

    def close(self) -> None:
        self.ws.close()


@pytest.mark.parametrize("token", [None, "drag-s3cret"])
def test_dragging_a_static_obstacles_gizmo_moves_it_through_the_runtime(token) -> None:
    """Letting go of a static obstacle's gizmo moves the obstacle there as a PUT would (the
    runtime's obstacles, the twin's); a drag into the robot is refused and the gizmo goes back;
    with a token set, a panel that has not entered it moves nothing. A moving obstacle has no
    gizmo."""
    from sloshless.controller.obstacles import Obstacle

    settings = Settings(viser_port=0, token=token)
    bridge = FakeBridge()
    rt = Runtime(settings, bridge)
    rt.start(warm_controller=False)
    viewer = Viewer(rt, settings)
    pillar = Obstacle(name="pillar", shape="cylinder", radius=0.15, height=2.0,
                      position=(1.6, 0.0, 0.0))
    walker = Obstacle(name="walker", shape="cylinder", radius=0.25, height=1.8,
                      position=(3.0, 3.0, 0.0), velocity=(0.0, -0.1, 0.0))
    peer = None
    try:
        viewer.start()
        rt.add_obstacle(pillar)
        rt.add_obstacle(walker)
        peer = ViserPeer(viewer.port)
        wait_for(lambda: viewer.panels and set(viewer.scene.obstacles) == {"pillar", "walker"})
        import viser

        nodes = viewer.scene.obstacles
        assert isinstance(nodes["pillar"].root, viser.TransformControlsHandle)
        assert not isinstance(nodes["walker"].root, viser.TransformControlsHandle)

        def pillar_at() -> tuple[float, float, float]:
            return next(o.position for o in rt.scene.obstacles if o.name == "pillar")

        if token is not None:
            peer.drag("/obstacles/pillar", (2.0, 1.0, 0.0))
            wait_for(lambda: not nodes["pillar"].dragging and tuple(
                nodes["pillar"].root.position) == pytest.approx((1.6, 0.0, 0.0)))
            assert pillar_at() == (1.6, 0.0, 0.0)  # locked: nothing moved
            (panel,) = viewer.panels.values()
            panel.token.value = token
        peer.drag("/obstacles/pillar", (2.0, 1.0, 0.0))
        assert wait_for(lambda: pillar_at() == (2.0, 1.0, 0.0))
        wait_for(lambda: tuple(nodes["pillar"].root.position) == pytest.approx((2.0, 1.0, 0.0)))
        peer.drag("/obstacles/pillar", (0.0, 0.0, 0.0))  # onto the robot: refused
        wait_for(lambda: not nodes["pillar"].dragging and tuple(
            nodes["pillar"].root.position) == pytest.approx((2.0, 1.0, 0.0)))  # back it goes
        assert pillar_at() == (2.0, 1.0, 0.0)
    finally:
        if peer is not None:
            peer.close()
        viewer.stop()
        rt.stop()


def test_floor_clicks_place_the_panels_shape_and_the_throw_is_aimed_at_the_tray() -> None:
    """'Floor click: places an obstacle' puts the panel's shape and size on the floor where the
    click's ray meets it (a sphere resting on it), named after the shape; 'does nothing' adds
    nothing; the throw is upright's, launched now from the robot's right, and passes 5 cm above
    the tray (where it is at the throw) after its 0.75 s flight."""
    from sloshless.app.viewer.panel import FLOOR_NOTHING, FLOOR_OBSTACLE
    from sloshless.sims.throws import AIM_ABOVE_TRAY_M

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
        panel.floor_mode.value = FLOOR_OBSTACLE
        panel.shape.value = "box"
        panel.box_size.value = (0.3, 0.5, 0.8)
        peer.click_floor(2.0, 1.0)
        boxes = wait_for(lambda: [o for o in rt.scene.obstacles if o.name == "box-1"])
        assert boxes[0].size == (0.3, 0.5, 0.8) and boxes[0].position == (2.0, 1.0, 0.0)
        panel.shape.value = "sphere"
        panel.radius.value = 0.25
        peer.click_floor(-1.5, 2.0)
        spheres = wait_for(lambda: [o for o in rt.scene.obstacles if o.name == "sphere-1"])
        assert spheres[0].radius == 0.25 and spheres[0].position == (-1.5, 2.0, 0.25)
        panel.floor_mode.value = FLOOR_NOTHING
        panel.floor_click(3.0, -2.0)
        assert [o.name for o in rt.scene.obstacles] == ["box-1", "sphere-1"]

        frame = wait_for(rt.latest_frame)
        panel._act("throw", panel._throw_ball)
        ball = next(o for o in rt.scene.obstacles if o.name == "ball")
        t0 = ball.launch_t
        assert t0 == pytest.approx(frame.t, abs=0.5)  # launched at the click, on the bridge clock
        assert ball.radius == 0.11 and ball.ballistic
        assert ball.velocity == pytest.approx((0.0, 2.67, 3.68), abs=1e-9)  # from the right
        aim = np.array(rt.latest_frame().tray.position) + [0.0, 0.0, AIM_ABOVE_TRAY_M]
        assert ball.position_at(t0 + 2.0 / 2.67) == pytest.approx(aim, abs=1e-6)
        assert ball.position[1] == pytest.approx(aim[1] - 2.0)  # 2 m to the side
    finally:
        if peer is not None:
            peer.close()
        viewer.stop()
        rt.stop()
