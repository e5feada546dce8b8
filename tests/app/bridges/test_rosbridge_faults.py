"""The rosbridge bridge when the robot misbehaves, against the project's rosbridge v2 peer acting
as the robot (it integrates the commands it receives): the server going away mid-goal, bad joint
states, a clock jump, a server that refuses our commands; and the protocol details a strict
server insists on (ids of unsubscribe/unadvertise, one sender of zeros, the start-up grace).
Nothing may crash: the service keeps serving and a new goal is reached afterwards."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from fastapi.testclient import TestClient

from sloshless.app.bridges.rosbridge import RECONNECT_MIN_S, RosbridgeBridge
from sloshless.app.main import create_app
from sloshless.app.settings import RosbridgeSettings, Settings
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.interface import Command
from tests.app.helpers import wait_for
from tests.app.rosbridge_peer import RosbridgePeer

JS_TOPIC = "/j2n6s300_driver/out/joint_state"
JV_TOPIC = "/j2n6s300_driver/in/joint_velocity"
ZERO_TWIST = {"linear": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


@pytest.fixture
def peer():
    p = RosbridgePeer().start()
    yield p
    p.stop()


@pytest.fixture
def robot(peer: RosbridgePeer) -> RosbridgePeer:
    """The peer as a robot at home: state follows the commands."""
    peer.q, peer.dq = list(kin.HOME_Q), [0.0] * 6
    peer.pose, peer.twist = (0.0, 0.0, 0.0), (0.0, 0.0)
    peer.integrate = True
    return peer


@pytest.fixture
def service(robot: RosbridgePeer):
    """The service on the peer. Its watchdog waits 0.5 s, not 0.1 s: these tests are about the
    faults they inject, and a loaded 2-core VM stalls the loop past 0.1 s at times (the 0.1 s
    watchdog itself is test_rosbridge.py's)."""
    s = Settings(viewer=False, controller="fake", controller_builds="thread", bridge="rosbridge",
                 rosbridge=RosbridgeSettings(url=robot.url, connect_timeout_s=3.0,
                                             watchdog_s=0.5))
    with TestClient(create_app(s, warm_controller=False)) as client:
        wait_for(lambda: client.get("/api/state").status_code == 200)
        yield client


def _bridge(client: TestClient) -> RosbridgeBridge:
    return client.app.state.runtime.bridge


def _goal_near_tray(client: TestClient, dx: float = 0.06) -> str:
    p = wait_for(lambda: client.get("/api/state").json())["tray"]["position"]
    r = client.post("/api/goals", json={"position": [p[0] + dx, p[1], p[2] - 0.02]})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _status(client: TestClient, goal_id: str) -> dict:
    return client.get(f"/api/goals/{goal_id}").json()


def _reached(client: TestClient, goal_id: str) -> dict:
    return wait_for(lambda: (g := _status(client, goal_id))["status"] not in ("pending", "active")
                    and g, timeout=60.0)


def _moving(peer: RosbridgePeer) -> bool:
    return any(m["msg"] != ZERO_TWIST for m in peer.ops("publish", "/cmd_vel")[-5:]) \
        or any(any(m["msg"][f"joint{i}"] for i in range(1, 7))
               for m in peer.ops("publish", JV_TOPIC)[-5:])


# ----------------------------------------------------------------------------- service level
@pytest.mark.slow
def test_server_gone_mid_goal_aborts_reports_reconnects_with_backoff_then_reaches(
        service: TestClient, robot: RosbridgePeer) -> None:
    first = _goal_near_tray(service, 0.08)
    wait_for(lambda: _moving(robot))
    robot.go_down()
    g = wait_for(lambda: (x := _status(service, first))["status"] == "aborted" and x)
    assert "not connected" in g["message"]
    seen: set[str] = set()

    def down_long_enough() -> bool:
        h = service.get("/api/health").json()
        assert h["loop"]["running"]  # the service keeps serving
        assert h["status"] == "degraded" and not h["bridge"]["connected"]
        seen.add(h["bridge"]["message"])
        return any("attempt 3" in m for m in seen)

    wait_for(down_long_enough, timeout=20.0, period=0.05)
    delays = sorted({float(m.split("reconnecting in ")[1].split(" s")[0]) for m in seen
                     if "reconnecting in" in m})
    assert delays[0] == RECONNECT_MIN_S and len(delays) >= 2 and delays[1] == 2 * delays[0]
    r = service.post("/api/goals", json={"position": g["position"]})
    assert r.status_code == 201  # accepted; aborted at once while the robot is away
    robot.come_back()
    wait_for(lambda: service.get("/api/health").json()["bridge"]["ok"], timeout=20.0)
    assert _bridge(service).reconnects == 1
    assert robot.connections == 2 and len(robot.ops("subscribe")) == 4  # re-subscribed
    done = _reached(service, _goal_near_tray(service, 0.05))
    assert done["status"] == "reached", done


def test_nan_joint_state_stops_reports_keeps_serving_and_recovers(service: TestClient,
                                                                  robot: RosbridgePeer) -> None:
    first = _goal_near_tray(service, 0.08)
    wait_for(lambda: _moving(robot))

    def nan_joint_3(msg: dict) -> dict:
        msg["position"][msg["name"].index("j2n6s300_joint_3")] = float("nan")
        return msg

    robot.corrupt = nan_joint_3
    g = wait_for(lambda: (x := _status(service, first))["status"] == "aborted" and x)
    assert "bad state from the robot" in g["message"] and "j2n6s300_joint_3" in g["message"]
    h = service.get("/api/health").json()
    assert h["bridge"]["connected"] and not h["bridge"]["ok"] and h["loop"]["running"]
    assert "not finite" in h["bridge"]["message"]
    n = len(robot.ops("publish", "/cmd_vel"))
    wait_for(lambda: len(robot.ops("publish", "/cmd_vel")) > n + 10)
    assert all(m["msg"] == ZERO_TWIST for m in robot.ops("publish", "/cmd_vel")[n:])
    assert service.post("/api/goals", json={"position": g["position"]}).status_code == 201
    robot.corrupt = None
    wait_for(lambda: service.get("/api/health").json()["bridge"]["ok"], timeout=30.0)
    done = _reached(service, _goal_near_tray(service, 0.05))
    assert done["status"] == "reached", done


def test_the_robots_clock_jumping_changes_nothing(service: TestClient,
                                                  robot: RosbridgePeer) -> None:
    goal = _goal_near_tray(service, 0.08)
    wait_for(lambda: _moving(robot))
    robot.stamp_offset_s = -3600.0  # an hour back (NTP step, a reset RTC)
    wait_for(lambda: len(robot.ops("publish", "/cmd_vel")) > 50)
    robot.stamp_offset_s = 86400.0 * 365  # a year ahead
    done = _reached(service, goal)
    assert done["status"] == "reached", done
    assert "bad state" not in service.get("/api/health").json()["bridge"]["message"]


def test_a_server_refusing_our_commands_is_a_fault(service: TestClient,
                                                   robot: RosbridgePeer) -> None:
    """What rosbridge-server-rs did with a JointVelocity definition lacking joint7: every command
    refused with a status error. Before, health said ok and the goal timed out after 60 s."""
    reason = "publish /j2n6s300_driver/in/joint_velocity: kinova_msgs/JointVelocity has no field " \
             "'joint7'"
    robot.reject[JV_TOPIC] = reason
    goal = _goal_near_tray(service, 0.08)
    g = wait_for(lambda: (x := _status(service, goal))["status"] == "aborted" and x)
    assert "rosbridge server error" in g["message"] and "joint7" in g["message"]
    h = service.get("/api/health").json()
    assert h["status"] == "degraded" and not h["bridge"]["ok"]
    assert "joint7" in h["bridge"]["message"]
    robot.reject.clear()
    wait_for(lambda: service.get("/api/health").json()["bridge"]["ok"], timeout=30.0)
    assert _reached(service, _goal_near_tray(service, 0.05))["status"] == "reached"


# ----------------------------------------------------------------------------- bridge level
@pytest.mark.parametrize("corrupt, why", [
    (lambda m: {**m, "name": m["name"][2:]}, "lacks j2n6s300_joint_6"),
    (lambda m: {**m, "position": ["a"] * len(m["position"])}, "not a number"),
    (lambda m: {**m, "position": m["position"][:3]}, "no position for"),
    (lambda m: [1, 2, 3], "not an object"),
    (lambda m: {**m, "name": 7}, "bad state"),
], ids=["missing-joints", "strings", "short", "not-an-object", "names-not-a-list"])
def test_garbage_joint_states_hold_the_robot_and_never_kill_the_reader(
        peer: RosbridgePeer, corrupt, why: str) -> None:
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url, connect_timeout_s=3.0))
    b.connect()
    try:
        good = b.read().state.q.tolist()
        peer.corrupt = corrupt
        st = wait_for(lambda: (s := (b.send(Command.zero()), b.status())[1]) and not s.ok and s)
        assert st.connected and why in st.message and JS_TOPIC in st.message
        assert b.read().state.q.tolist() == pytest.approx(good)  # the bad message was dropped
        peer.corrupt = None  # the reader is alive: good state clears the fault
        assert wait_for(lambda: (b.send(Command.zero()), b.status().ok)[1], timeout=10.0)
    finally:
        b.close()


def test_unsubscribe_and_unadvertise_carry_the_ids_used_to_register(peer: RosbridgePeer) -> None:
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url))
    b.connect()
    b.close()
    wait_for(lambda: len(peer.ops("unadvertise")) == 2 and len(peer.ops("unsubscribe")) == 2)
    for do, undo in (("subscribe", "unsubscribe"), ("advertise", "unadvertise")):
        ids = {m["topic"]: m["id"] for m in peer.ops(do)}
        assert {m["topic"]: m["id"] for m in peer.ops(undo)} == ids
        assert len(set(ids.values())) == 2


def test_one_sender_of_zeros_while_the_watchdog_holds(peer: RosbridgePeer) -> None:
    """While tripped, the loop's own commands are not sent (it keeps calling send at 100 Hz):
    every zero the robot gets is one the watchdog queued, none twice."""
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url, connect_timeout_s=3.0))
    b.connect()
    try:
        stop = threading.Event()

        def loop() -> None:  # the control loop, commanding motion regardless
            while not stop.wait(0.01):
                b.send(Command(0.3, 0.1, np.full(6, 0.1)))

        t = threading.Thread(target=loop, daemon=True)
        t.start()
        wait_for(lambda: peer.ops("publish", "/cmd_vel"))
        peer.publishing = False
        wait_for(lambda: not b.status().ok)
        n = len(peer.ops("publish", "/cmd_vel"))
        wait_for(lambda: len(peer.ops("publish", "/cmd_vel")) > n + 30)
        stop.set()
        t.join()
        received = peer.ops("publish", "/cmd_vel")
        zeros = [m for m in received if m["msg"] == ZERO_TWIST]
        assert all(m["msg"] == ZERO_TWIST for m in received[n + 2:])  # 2 may be in flight
        assert 30 <= len(zeros) <= b.zero_batches
        assert b.trips == 1
    finally:
        b.close()


def test_start_up_grace_before_the_first_odometry_is_a_clear_state(peer: RosbridgePeer) -> None:
    peer.publishing = False  # nothing yet: connect waits, the bridge says what it waits for
    b = RosbridgeBridge(RosbridgeSettings(url=peer.url, connect_timeout_s=5.0))
    done = threading.Thread(target=b.connect, daemon=True)
    done.start()
    st = wait_for(lambda: (s := b.status()).connected and s)
    assert not st.ok and st.message.startswith("starting: waiting for the first message on")
    assert JS_TOPIC in st.message and "/odometry/filtered" in st.message
    peer.publishing = True
    done.join(10.0)
    try:
        assert wait_for(lambda: (b.send(Command.zero()), b.status().ok)[1])
        assert b.trips == 0  # no "silent for 1000000000.00 s" at connect
    finally:
        b.close()

