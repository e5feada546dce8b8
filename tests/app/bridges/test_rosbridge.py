"""The rosbridge bridge against a real rosbridge v2 protocol peer: exact messages, mapping by
name, the watchdog, and the whole service driving it."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from sloshless.app.bridges.rosbridge import RosbridgeBridge
from sloshless.app.bridges.rosbridge_msgs import parse_joint_state, yaw_from_quaternion
from sloshless.app.errors import BridgeError
from sloshless.app.settings import RosbridgeSettings, Settings
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.interface import Command
from tests.app.helpers import wait_for
from tests.app.rosbridge_peer import RosbridgePeer
from tests.robots import shipped_robot

JV_TOPIC = "/j2n6s300_driver/in/joint_velocity"
ZERO_TWIST = {"linear": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
ZERO_JV = {f"joint{i}": 0.0 for i in range(1, 8)}


@pytest.fixture
def peer():
    p = RosbridgePeer().start()
    yield p
    p.stop()


@pytest.fixture
def bridge(peer: RosbridgePeer):
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url, connect_timeout_s=3.0))
    b.connect()
    yield b
    b.close()


def _strip_id(op: dict) -> dict:
    assert op["id"].startswith("sloshless:")
    return {k: v for k, v in op.items() if k != "id"}


def test_connect_advertises_then_subscribes(peer: RosbridgePeer,
                                            bridge: RosbridgeBridge) -> None:
    first = [_strip_id(m) for m in peer.received[:4]]
    assert first == [
        {"op": "advertise", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"},
        {"op": "advertise", "topic": JV_TOPIC, "type": "kinova_msgs/JointVelocity"},
        {"op": "subscribe", "topic": "/j2n6s300_driver/out/joint_state",
         "type": "sensor_msgs/JointState", "queue_length": 1},
        {"op": "subscribe", "topic": "/odometry/filtered", "type": "nav_msgs/Odometry",
         "queue_length": 1},
    ]
    assert bridge.status().connected
    # ok once the peer's first joint state and odometry have arrived (it publishes at 100 Hz)
    wait_for(lambda: bridge.status().ok, timeout=5.0)


def test_send_publishes_twist_and_joint_velocity_in_deg_per_s(peer: RosbridgePeer,
                                                              bridge: RosbridgeBridge) -> None:
    dq = [0.1, -0.2, 0.3, -0.4, 0.5, math.pi / 4]
    cmd = Command(0.3, -0.25, np.array(dq))
    # sent every poll, like the control loop: the watchdog rightly zeroes a command while the
    # peer's state is late (before its first message, or a gap > 100 ms on a loaded machine)
    twist = wait_for(lambda: (bridge.send(cmd), [m for m in peer.ops("publish", "/cmd_vel")
                                                 if m["msg"]["linear"]["x"] == 0.3])[1])[0]
    assert twist == {"op": "publish", "topic": "/cmd_vel",
                     "msg": {"linear": {"x": 0.3, "y": 0.0, "z": 0.0},
                             "angular": {"x": 0.0, "y": 0.0, "z": -0.25}}}
    jv = wait_for(lambda: [m for m in peer.ops("publish", JV_TOPIC) if m["msg"]["joint1"]])[0]
    assert set(jv) == {"op", "topic", "msg"}
    assert set(jv["msg"]) == {f"joint{i}" for i in range(1, 8)}
    expected = [math.degrees(w) for w in dq] + [0.0]
    assert [jv["msg"][f"joint{i}"] for i in range(1, 8)] == pytest.approx(expected, abs=1e-12)
    assert jv["msg"]["joint6"] == pytest.approx(45.0)


def test_read_maps_joints_by_name_and_odometry(peer: RosbridgePeer,
                                               bridge: RosbridgeBridge) -> None:
    s = bridge.read().state
    assert s.q.tolist() == pytest.approx(peer.q)  # published reversed, with fingers in between
    assert s.dq.tolist() == pytest.approx(peer.dq)
    assert s.base_pose.tolist() == pytest.approx(list(peer.pose))
    assert s.base_twist.tolist() == pytest.approx(list(peer.twist))


def test_watchdog_zeroes_velocities_when_state_stops(peer: RosbridgePeer,
                                                     bridge: RosbridgeBridge) -> None:
    peer.publishing = False

    def tick():  # the control loop goes on sending, as the service's does: only the state stops
        bridge.send(Command(0.4, 0.0, np.zeros(6)))  # (sent alone, the loop's own silence could
        st = bridge.status()                         # trip the watchdog first on a busy VM)
        return not st.ok and st

    status = wait_for(tick)
    assert "joint_state silent" in status.message and "watchdog" in status.message
    # the loop's last sends before the trip are ahead of the watchdog's zeros on the socket
    wait_for(lambda: peer.ops("publish", "/cmd_vel")[-1]["msg"] == ZERO_TWIST)
    n = len(peer.ops("publish", "/cmd_vel"))
    bridge.send(Command(0.4, 0.0, np.full(6, 0.2)))  # refused while tripped
    wait_for(lambda: len(peer.ops("publish", "/cmd_vel")) > n + 3)
    later = peer.ops("publish", "/cmd_vel")[n:]
    assert all(m["msg"] == ZERO_TWIST for m in later)
    assert all(m["msg"] == ZERO_JV for m in peer.ops("publish", JV_TOPIC)[n:])
    peer.publishing = True  # state and commands flowing again: the watchdog clears
    assert wait_for(lambda: (bridge.send(Command.zero()), bridge.status().ok)[1])


def test_watchdog_zeroes_velocities_when_the_loop_stalls(peer: RosbridgePeer,
                                                         bridge: RosbridgeBridge) -> None:
    bridge.send(Command(0.4, 0.1, np.full(6, 0.1)))
    status = wait_for(lambda: (st := bridge.status()) and not st.ok and st)
    assert "control loop stalled" in status.message
    assert wait_for(lambda: peer.ops("publish", "/cmd_vel")[-1]["msg"] == ZERO_TWIST)
    assert bridge.trips >= 1


def test_close_stops_and_unregisters(peer: RosbridgePeer) -> None:
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url))
    b.connect()
    b.send(Command(0.2, 0.0, np.zeros(6)))
    b.close()
    wait_for(lambda: peer.ops("unadvertise"))
    assert peer.ops("publish", "/cmd_vel")[-1]["msg"] == ZERO_TWIST
    assert {m["topic"] for m in peer.ops("unsubscribe")} == {
        "/j2n6s300_driver/out/joint_state", "/odometry/filtered"}
    assert {m["topic"] for m in peer.ops("unadvertise")} == {"/cmd_vel", JV_TOPIC}
    assert not b.status().connected
    b.close()


def test_topics_are_configurable() -> None:
    peer = RosbridgePeer(joint_state_topic="/arm/joint_states", odom_topic="/odom").start()
    try:
        cfg = RosbridgeSettings(url=peer.url, cmd_vel_topic="/jackal/cmd_vel",
                                joint_state_topic="/arm/joint_states", odom_topic="/odom")
        b = RosbridgeBridge(cfg)
        b.connect()
        b.send(Command(0.1, 0.0, np.zeros(6)))
        wait_for(lambda: peer.ops("publish", "/jackal/cmd_vel"))
        assert {m["topic"] for m in peer.ops("subscribe")} == {"/arm/joint_states", "/odom"}
        b.close()
    finally:
        peer.stop()


def test_unreachable_robot_is_a_clear_error() -> None:
    b = RosbridgeBridge(RosbridgeSettings(url="ws://127.0.0.1:1", connect_timeout_s=0.5))
    with pytest.raises(BridgeError, match="rosbridge at ws://127.0.0.1:1"):
        b.connect()


def test_joint_state_parsing_rejects_missing_or_bad_joints() -> None:
    names = list(kin.ARM_JOINTS)
    with pytest.raises(ValueError, match="lacks j2n6s300_joint_6"):
        parse_joint_state({"name": names[:5], "position": [0.0] * 5})
    with pytest.raises(ValueError, match="not finite"):
        parse_joint_state({"name": names, "position": [0.0] * 5 + [float("nan")]})
    assert yaw_from_quaternion(math.cos(0.4), 0.0, 0.0, math.sin(0.4)) == pytest.approx(0.8)


def test_service_drives_the_robot_through_rosbridge(peer: RosbridgePeer,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from fastapi.testclient import TestClient

    from sloshless.app.main import create_app

    s = Settings(viewer=False, controller="fake", controller_builds="thread", bridge="rosbridge",
                 rosbridge=RosbridgeSettings(url=peer.url))
    with TestClient(create_app(s, warm_controller=False)) as client:
        frame = wait_for(lambda: client.get("/api/state").json())
        assert frame["base"]["x"] == pytest.approx(1.5) and frame["cup"] is None
        assert frame["bridge"]["name"] == "rosbridge"
        p = frame["tray"]["position"]
        r = client.post("/api/goals", json={"position": [p[0] + 0.2, p[1], p[2]]})
        assert r.status_code == 201
        wait_for(lambda: any(m["msg"]["linear"]["x"] != 0.0 or m["msg"]["angular"]["z"] != 0.0
                             for m in peer.ops("publish", "/cmd_vel")))
        assert client.post("/api/reset").status_code == 409
        peer.publishing = False  # the robot goes silent: the goal is aborted, robot stopped
        g = wait_for(lambda: (x := client.get(f"/api/goals/{r.json()['id']}").json())["status"]
                     == "aborted" and x)
        assert "watchdog" in g["message"]
        assert client.get("/api/health").json()["bridge"]["ok"] is False


def test_the_topics_and_the_arm_command_come_from_the_robot_file() -> None:
    """The default robot's file gives kinova-ros's topics and JointVelocity; the Gen3's gives
    ros2_control's forward_velocity_controller (Float64MultiArray, rad/s); a setting overrides
    one topic; an omni base has the same base topics, a fixed one none."""
    from sloshless.app.bridges import rosbridge_msgs as msgs
    from sloshless.app.bridges.rosbridge import BridgeTopics, resolve_topics
    from sloshless.controller.robot_description import ROBOTS_DIR, load_robot_description

    default = resolve_topics(RosbridgeSettings(), load_robot_description())
    assert default == BridgeTopics("/cmd_vel", "/j2n6s300_driver/in/joint_velocity",
                                   "kinova_msgs/JointVelocity",
                                   "/j2n6s300_driver/out/joint_state", "/odometry/filtered")
    gen3 = resolve_topics(RosbridgeSettings(odom_topic="/odom"),
                          load_robot_description(ROBOTS_DIR / "jackal-gen3.yaml"))
    assert (gen3.arm_command, gen3.arm_command_type, gen3.odom) == (
        "/forward_velocity_controller/commands", "std_msgs/Float64MultiArray", "/odom")
    assert msgs.arm_velocity(gen3.arm_command_type, [0.1] * 7)["data"] == [0.1] * 7
    assert msgs.arm_velocity(default.arm_command_type, [0.1] * 6)["joint1"] == \
        pytest.approx(5.729578, abs=1e-6)  # deg/s
    omni = resolve_topics(RosbridgeSettings(),
                          load_robot_description(ROBOTS_DIR / "ridgeback-ur5e.yaml"))
    assert (omni.cmd_vel, omni.odom) == ("/cmd_vel", "/odometry/filtered")
    table = resolve_topics(RosbridgeSettings(cmd_vel_topic="/cmd_vel"),
                           load_robot_description(ROBOTS_DIR / "table-ur5e.yaml"))
    assert (table.cmd_vel, table.odom, table.state) == (None, None, ("/joint_states",))


@contextlib.contextmanager
def _robot_peer(robot, **peer_kwargs):
    """A peer publishing ``robot``'s joints (``/joint_states``, ros2_control's arm command
    unless given) and a connected bridge of ``robot`` to it, ready: ``(peer, bridge)``."""
    peer_kwargs.setdefault("joint_velocity_topic", "/forward_velocity_controller/commands")
    peer = RosbridgePeer(joint_state_topic="/joint_states", joint_names=list(robot.joint_names),
                         **peer_kwargs).start()
    try:
        b = RosbridgeBridge(RosbridgeSettings(url=peer.url, connect_timeout_s=3.0), robot=robot)
        b.connect()
        try:
            wait_for(lambda: b.status().ok, timeout=5.0)
            yield peer, b
        finally:
            b.close()
    finally:
        peer.stop()


def test_a_gen3_bridge_sends_float64_multi_arrays_of_its_seven_joints() -> None:
    """Through the peer: the Gen3 on the Jackal advertises Float64MultiArray on ros2_control's
    topic and publishes its 7 joint rates in rad/s."""
    with _robot_peer(shipped_robot("jackal-gen3")) as (peer, b):
        b.send(Command(0.1, 0.0, np.full(7, 0.05)))
        sent = wait_for(lambda: [op for op in peer.ops("publish",
                                                       "/forward_velocity_controller/commands")
                                 if op["msg"]["data"][0] != 0.0], timeout=5.0)
        assert sent[0]["msg"]["data"] == pytest.approx([0.05] * 7)
        adv = peer.ops("advertise", "/forward_velocity_controller/commands")
        assert adv and adv[0]["type"] == "std_msgs/Float64MultiArray"


def test_an_omni_base_gets_its_sideways_speed_in_linear_y_both_ways() -> None:
    """Through the peer: the UR5e on an omni base publishes ``linear.y`` on cmd_vel and reads
    the odometry's ``linear.y`` into its state's ``(vx, vy, omega)``."""
    with _robot_peer(shipped_robot("ridgeback-ur5e")) as (peer, b):
        peer.twist_y = -0.15
        wait_for(lambda: b.read().state.base_twist[1] == -0.15, timeout=5.0)
        assert b.read().state.base_twist.tolist() == [0.25, -0.15, -0.1]
        b.send(Command(0.2, 0.3, np.zeros(6), vy=-0.4))
        sent = wait_for(lambda: [op["msg"] for op in peer.ops("publish", "/cmd_vel")
                                 if op["msg"]["linear"]["x"] != 0.0], timeout=5.0)
        assert sent[0] == {"linear": {"x": 0.2, "y": -0.4, "z": 0.0},
                           "angular": {"x": 0.0, "y": 0.0, "z": 0.3}}


def test_a_fixed_base_neither_commands_a_base_nor_waits_for_odometry() -> None:
    """Through the peer: the UR5e on a table advertises only its arm's command and subscribes
    only its joint states; it stands at the origin, with no base velocity."""
    with _robot_peer(shipped_robot("table-ur5e")) as (peer, b):
        state = b.read().state
        assert state.base_pose.tolist() == [0.0, 0.0, 0.0] and state.base_twist.size == 0
        b.send(Command(0.0, 0.0, np.full(6, 0.05)))
        wait_for(lambda: peer.ops("publish", "/forward_velocity_controller/commands"),
                 timeout=5.0)
        assert not peer.ops("advertise", "/cmd_vel") and not peer.ops("publish", "/cmd_vel")
        assert not peer.ops("subscribe", "/odometry/filtered")
    assert not peer.ops("publish", "/cmd_vel")  # not even the zeros of a stop
