"""The MoveIt relay (:mod:`app.bridges.moveit_relay`) against the strict third-party rosbridge
server (rosbridge-server-rs, see test_rosbridge_strict.py), with a roslibpy client as MoveIt
(``moveit_rs_client.py``): a ``moveit_msgs/DisplayTrajectory`` of the shipped violent dash goes
through the server to the relay, and its verdict and the retimed
``trajectory_msgs/JointTrajectory`` come back through it.

The server converts every message by the ROS interface packages installed beside it, and the
shared set-up installs neither trajectory_msgs nor moveit_msgs: ``ros_interfaces/setup_overlay.sh``
(run by ``make rosbridge-rs``) adds them, trajectory_msgs and shape_msgs from the pip ROS 2 Jazzy
wheels and moveit_msgs (DisplayTrajectory and what it holds, MoveIt 2's fields) with
object_recognition_msgs built from ``ros_interfaces/``, and writes the start script these tests
use. Where the overlay is not built, they skip and say so."""

from __future__ import annotations

import copy
import json
import subprocess
from pathlib import Path

import pytest

from sloshless.app.bridges.moveit_relay import MoveItRelay
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.retime import retime
from sloshless.controller.trajectory_check import check_trajectory
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest
from tests.app.bridges.strict_server import OVERLAY_START, ROS_PYTHON, strict_server
from tests.app.bridges.test_moveit_relay import EXAMPLES, SETTINGS, _display
from tests.app.helpers import wait_for

START = OVERLAY_START
MOVEIT = Path(__file__).parents[1] / "moveit_rs_client.py"
SETUP = Path(__file__).parent / "ros_interfaces" / "setup_overlay.sh"

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not (START.is_file() and ROS_PYTHON.is_file()),
    reason=f"rosbridge-server-rs with the moveit_msgs overlay is not set up here ({START} is "
           f"missing): run `make rosbridge-rs` (shared/tools/rosbridge-server-rs/setup.sh, then "
           f"{SETUP.relative_to(Path(__file__).parents[3])})")]


@pytest.fixture
def moveit_server(tmp_path: Path):
    """The overlay's server on a free port (its own DDS domain): ``(port, log path)``."""
    log_path = tmp_path / "server.log"
    with strict_server(START, log_path) as port:
        yield port, log_path


def _plan(example: str) -> dict:
    """The example as MoveIt displays it, its start state the plan's first point."""
    msg = _display(example)
    jt = msg["trajectory"][0]["joint_trajectory"]
    msg["trajectory_start"] = {"joint_state": {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "odom"},
        "name": jt["joint_names"], "position": jt["points"][0]["positions"],
        "velocity": [], "effort": []}, "is_diff": False}
    return msg


def _unreadable() -> dict:
    """A well-formed DisplayTrajectory of a joint the robot does not have."""
    msg = copy.deepcopy(_plan("violent_dash.json"))
    jt = msg["trajectory"][0]["joint_trajectory"]
    jt["joint_names"] = ["nope"]
    jt["points"] = [{"positions": [0.0], "time_from_start": {"sec": t, "nanosec": 0}}
                    for t in (0, 1)]
    return msg


def _seconds(d: dict) -> float:
    return d["sec"] + d["nanosec"] * 1e-9


def test_a_display_trajectory_through_the_strict_server_gets_the_retimed_one(
        moveit_server, tmp_path: Path) -> None:
    port, log = moveit_server
    robot = RobotModel()
    cup = CupConfig(**json.loads((EXAMPLES / "violent_dash.json").read_text())["cup"])
    relay = MoveItRelay(f"ws://127.0.0.1:{port}", SETTINGS,
                        lambda req: retime(req, robot=robot, payload=cup)).start()
    spec = tmp_path / "plans.json"
    spec.write_text(json.dumps({
        "display_topic": SETTINGS.display_topic, "verdict_topic": SETTINGS.verdict_topic,
        "retimed_topic": SETTINGS.retimed_topic,
        "plans": [{"msg": _plan("violent_dash.json"), "error": False},
                  {"msg": _unreadable(), "error": True}]}))
    try:
        wait_for(lambda: relay.connected, timeout=10.0)  # its advertise and subscribe sent
        moveit = subprocess.run([str(ROS_PYTHON), str(MOVEIT), str(port), "25", str(spec)],
                                capture_output=True, text=True, timeout=60)
    finally:
        relay.close()
    assert moveit.returncode == 0, moveit.stdout + moveit.stderr
    got = json.loads(moveit.stdout.strip().splitlines()[-1])
    text = log.read_text()
    good = [v for v in got["verdicts"] if not v["error"]]
    bad = [v for v in got["verdicts"] if v["error"]]
    assert good and bad, (got, text, moveit.stderr)
    # the plan as MoveIt timed it spills; the retimed one passes (every copy of it alike)
    verdict = good[0]
    assert verdict["passes"] is False and verdict["retimed_passes"] is True, verdict
    assert "spill" in verdict["first_violation"], verdict
    assert verdict["duration_s"] == pytest.approx(1.1)
    assert {(v["passes"], v["retimed_passes"], v["retimed_duration_s"]) for v in good} == \
        {(False, True, verdict["retimed_duration_s"])}, good
    # the retimed trajectory, as the strict server delivered it (ROS 2 durations)
    assert len(got["retimed"]) == len(good), got["retimed"]
    retimed = got["retimed"][0]
    assert retimed["joint_names"] == json.loads(
        (EXAMPLES / "violent_dash.json").read_text())["joint_names"]
    assert len(retimed["points"]) >= 2
    assert all(set(p["time_from_start"]) == {"sec", "nanosec"} for p in retimed["points"])
    assert _seconds(retimed["points"][-1]["time_from_start"]) == pytest.approx(
        verdict["retimed_duration_s"], abs=1e-6)
    again = check_trajectory(TrajectoryCheckRequest.model_validate(
        {"joint_trajectory": retimed, "cup": cup.model_dump()}), robot=robot)
    assert not again.spills, again.first_violation()
    # the plan it cannot read: a verdict naming why, and no trajectory for it
    assert "nope" in bad[0]["error"] and not bad[0]["retimed_passes"], bad
    # nothing of ours the server could not convert
    assert got["status"] == [], got["status"]
    assert " ERROR " not in text, text
