"""The bridge against a strict third-party rosbridge v2 server: rosbridge-server-rs 0.1.6 (Rust,
on pip-installed ROS 2 Jazzy libraries), with a roslibpy client as the robot
(``rosbridge_rs_robot.py``). The server is built by ``shared/tools/rosbridge-server-rs/setup.sh``
into ``$ROSBRIDGE_RS_CACHE`` (default ``~/.cache/rosbridge-server-rs``, about 40 s and 356 MB);
where it has not been built, these tests skip and say so: it is not a package ``make test``
installs.

What the strict server showed before: ``unsubscribe``/``unadvertise`` with new ids were refused,
and its ``status`` errors about our messages went unnoticed (health said ok while every command
was refused)."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from sloshless.app.bridges.rosbridge import RosbridgeBridge
from sloshless.app.settings import MocapSettings, RosbridgeSettings
from sloshless.controller.interface import Command
from tests.app.bridges.strict_server import ROS_PYTHON, START, strict_server
from tests.app.helpers import wait_for

ROBOT = Path(__file__).parents[1] / "rosbridge_rs_robot.py"

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not (START.is_file() and ROS_PYTHON.is_file()),
    reason=f"rosbridge-server-rs is not set up here ({START} is missing): run "
           "shared/tools/rosbridge-server-rs/setup.sh to build it")]


@pytest.fixture(name="strict_server")
def strict_server_fixture(tmp_path: Path):
    """The shared set-up's server on a free port (its own DDS domain): ``(port, log path)``."""
    log_path = tmp_path / "server.log"
    with strict_server(START, log_path) as port:
        yield port, log_path


def _robot(port: int, seconds: float, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([str(ROS_PYTHON), str(ROBOT), str(port), str(seconds), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _drive(bridge: RosbridgeBridge, seconds: float) -> list[tuple[bool, str]]:
    """Command motion at 100 Hz for ``seconds``; every distinct status seen."""
    seen: list[tuple[bool, str]] = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        bridge.send(Command(0.2, 0.1, np.full(6, 0.05)))
        st = bridge.status()
        if not seen or seen[-1] != (st.ok, st.message):
            seen.append((st.ok, st.message))
        time.sleep(0.01)
    return seen


def _ros2_control_run(port: int, robot, command: Command) -> tuple[object, dict]:
    """``robot`` (its joints under ros2_control) behind the strict server on ``port``, sent
    ``command`` at 100 Hz for 3 s by the bridge: the bridge's last state and what the robot
    got (its summary line)."""
    node = _robot(port, 8.0, "ros2_control", ",".join(robot.joint_names),
                  ",".join(str(v) for v in robot.home))
    bridge = RosbridgeBridge(RosbridgeSettings(url=f"ws://127.0.0.1:{port}",
                                               connect_timeout_s=20.0, watchdog_s=0.5),
                             robot=robot)
    try:
        bridge.connect()
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:
            bridge.send(command)
            time.sleep(0.01)
        assert bridge.status().ok, bridge.status()
        state = bridge.read().state
    finally:
        bridge.close()
    out, _ = node.communicate(timeout=60)
    return state, json.loads(out.strip().splitlines()[-1])


def test_commands_reach_the_robot_and_close_unregisters_by_id(strict_server) -> None:
    port, log = strict_server
    robot = _robot(port, 10.0)
    bridge = RosbridgeBridge(RosbridgeSettings(url=f"ws://127.0.0.1:{port}",
                                               connect_timeout_s=20.0, watchdog_s=0.5))
    try:
        bridge.connect()  # waits for the robot's first joint state and odometry
        seen = _drive(bridge, 3.0)
        assert not [m for _, m in seen if "rosbridge server" in m], seen
        assert bridge.read().state.q.tolist() == pytest.approx(
            [4.8046852, 2.92482, 1.002, 4.2031852, 1.4458, 1.3233])
    finally:
        bridge.close()
    out, _ = robot.communicate(timeout=60)
    got = json.loads(out.strip().splitlines()[-1])
    assert got["moving_cmd_vel"] > 50 and got["joint_velocity"] > 50, got
    assert set(got["last_joint_velocity"]) == {f"joint{i}" for i in range(1, 8)}
    text = log.read_text()
    unsubscribed = [line for line in text.splitlines() if "Unsubscribed" in line]
    for topic in ("/j2n6s300_driver/out/joint_state", "/odometry/filtered"):  # ours: by their ids
        assert any(line.endswith(f"topic={topic}") for line in unsubscribed), text
    assert " ERROR " not in text, text


def test_a_gen3_under_ros2_control_gets_float64_multi_arrays(strict_server) -> None:
    """The Gen3 on the Jackal (its robot file: ros2_control's forward_velocity_controller): the
    strict server converts our std_msgs/Float64MultiArray of its 7 joint rates (rad/s)."""
    from tests.robots import shipped_robot

    port, log = strict_server
    gen3 = shipped_robot("jackal-gen3")
    state, got = _ros2_control_run(port, gen3, Command(0.2, 0.1, np.full(gen3.n_arm, 0.05)))
    assert state.q.tolist() == pytest.approx(list(gen3.home))
    assert got["moving_cmd_vel"] > 50 and got["joint_velocity"] > 50, got
    last = got["last_joint_velocity"]["data"]
    assert len(last) == gen3.n_arm and set(last) <= {0.0, 0.05}, last  # rad/s, as sent
    assert " ERROR " not in log.read_text(), log.read_text()


def test_an_omni_base_gets_linear_y_through_the_strict_server(strict_server) -> None:
    """The UR5e on an omni base (ros2_control's arm command): the strict server converts our
    Twist with its sideways speed in ``linear.y``."""
    from tests.robots import shipped_robot

    port, log = strict_server
    ur5e = shipped_robot("ridgeback-ur5e")
    state, got = _ros2_control_run(port, ur5e,
                                   Command(0.2, 0.1, np.full(ur5e.n_arm, 0.05), vy=-0.3))
    assert state.base_twist.tolist() == [0.0, 0.0, 0.0]
    assert got["moving_cmd_vel"] > 50, got
    assert got["last_moving_cmd_vel"]["linear"] == {"x": 0.2, "y": -0.3, "z": 0.0}, got
    assert " ERROR " not in log.read_text(), log.read_text()


def test_a_command_the_server_cannot_convert_holds_the_robot(strict_server) -> None:
    """The arm's JointVelocity sent on the base's Twist topic: the server refuses the advertise
    and every command with status errors; the bridge holds the robot and names the reason."""
    port, _ = strict_server
    robot = _robot(port, 8.0)
    bridge = RosbridgeBridge(RosbridgeSettings(url=f"ws://127.0.0.1:{port}",
                                               connect_timeout_s=20.0, watchdog_s=0.5,
                                               joint_velocity_topic="/cmd_vel"))
    try:
        bridge.connect()
        seen = _drive(bridge, 2.0)
        held = [m for ok, m in seen if not ok and m.startswith("rosbridge server error")]
        assert held, seen
        assert any("JointVelocity" in m or "joint1" in m for m in held), held
    finally:
        bridge.close()
        robot.kill()
        robot.communicate(timeout=30)


def test_motion_capture_poses_through_the_strict_server(strict_server) -> None:
    """vrpn_client_ros's PoseStamped on a ROS 2 server (stamps {sec, nanosec}), converted by the
    server for our subscription: the track is ok, the walker's velocity estimated from them."""
    port, _ = strict_server
    robot = _robot(port, 8.0, "mocap")
    mocap = MocapSettings(obstacles=[{"name": "walker", "shape": "cylinder", "radius": 0.25,
                                      "height": 1.8}])
    bridge = RosbridgeBridge(RosbridgeSettings(url=f"ws://127.0.0.1:{port}",
                                               connect_timeout_s=20.0, watchdog_s=0.5,
                                               mocap=mocap))
    try:
        bridge.connect()

        def tracked():  # a full fit window of poses (0.1 s)
            bridge.send(Command.zero())
            obs, (track,) = bridge.read().obstacles, bridge.tracks()
            return track.received >= 20 and obs and (obs[0], track)

        walker, track = wait_for(tracked, timeout=10.0)
        assert walker.velocity == pytest.approx((0.5, 0.2, 0.0), abs=0.02)
        assert walker.position[0] > 3.0
        assert track.state == "ok" and track.rejected == 0, track
        assert not [m for _, m in _drive(bridge, 0.5) if "rosbridge server" in m]
    finally:
        bridge.close()
        robot.kill()
        robot.communicate(timeout=30)
