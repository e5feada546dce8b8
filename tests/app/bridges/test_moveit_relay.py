"""MoveIt's plans over rosbridge (:mod:`app.bridges.moveit_relay`), against the project's own
rosbridge peer: a ``moveit_msgs/DisplayTrajectory`` published on ``/display_planned_path`` gets
a verdict (``std_msgs/String`` of JSON) and, where the retimed plan passes, the retimed
``trajectory_msgs/JointTrajectory``; a plan that cannot be read gets a verdict naming why; and
``sloshless serve`` runs the relay when ``moveit_relay.enabled``."""

from __future__ import annotations

import json

import pytest

from sloshless.app.bridges.moveit_relay import MoveItRelay, plan_request
from sloshless.app.settings import MoveItRelaySettings
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel, shipped_urdf_path
from sloshless.controller.retime import retime
from sloshless.controller.trajectory_check import check_trajectory
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest
from tests.app.helpers import free_port, serve_running, wait_for
from tests.app.rosbridge_peer import RosbridgePeer

EXAMPLES = shipped_urdf_path().parent / "examples"
SETTINGS = MoveItRelaySettings(enabled=True)


def _display(example: str, split_at: int | None = None) -> dict:
    """A DisplayTrajectory of a shipped example (ROS 2 durations), its points in one segment
    or split in two at point ``split_at`` (the second segment's clock restarting there)."""
    data = json.loads((EXAMPLES / example).read_text())

    def dur(t: float) -> dict:
        sec = int(t)
        return {"sec": sec, "nanosec": int(round((t - sec) * 1e9))}

    points = data["points"]
    times = [p["time_from_start"] for p in points]
    times = [t if isinstance(t, int | float) else t["secs"] + t["nsecs"] * 1e-9 for t in times]
    segments = [list(range(len(points)))] if split_at is None else \
        [list(range(split_at + 1)), list(range(split_at, len(points)))]
    trajectory = []
    for seg in segments:
        t0 = times[seg[0]] if seg[0] else 0.0
        trajectory.append({"joint_trajectory": {
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "odom"},
            "joint_names": data["joint_names"],
            "points": [{**points[k], "time_from_start": dur(times[k] - t0)} for k in seg]},
            "multi_dof_joint_trajectory": {"joint_names": [], "points": []}})
    return {"model_id": "jackal_j2n6s300", "trajectory": trajectory,
            "trajectory_start": {"joint_state": {"name": [], "position": []}}}


def test_a_plan_of_two_segments_is_read_as_one_trajectory() -> None:
    whole = plan_request(_display("violent_dash.json"))
    split = plan_request(_display("violent_dash.json", split_at=2))
    assert [p.t for p in split.joint_trajectory.points] == \
        pytest.approx([p.t for p in whole.joint_trajectory.points])
    bad = _display("violent_dash.json")
    bad["trajectory"][0]["multi_dof_joint_trajectory"] = {"joint_names": ["virtual"],
                                                         "points": [{}]}
    with pytest.raises(ValueError, match="multi_dof_joint_trajectory"):
        plan_request(bad)
    with pytest.raises(ValueError, match="DisplayTrajectory"):
        plan_request({"trajectory": "nope"})


@pytest.fixture
def peer():
    p = RosbridgePeer().start()
    yield p
    p.stop()


def _once(msg: dict):
    sent = []

    def make(now: float):
        if sent:
            return None
        sent.append(now)
        return msg
    return make


def _published(peer: RosbridgePeer, topic: str) -> list[dict]:
    return [op["msg"] for op in peer.ops("publish", topic)]


def test_the_relay_answers_a_spilling_plan_with_its_verdict_and_the_retimed_one(peer) -> None:
    robot = RobotModel()
    cup = CupConfig(**json.loads((EXAMPLES / "violent_dash.json").read_text())["cup"])
    relay = MoveItRelay(peer.url, SETTINGS,
                        lambda req: retime(req, robot=robot, payload=cup)).start()
    try:
        wait_for(lambda: peer.ops("subscribe", SETTINGS.display_topic), timeout=10.0)
        assert {op["type"] for op in peer.ops("advertise")} == {
            "std_msgs/String", "trajectory_msgs/JointTrajectory"}
        peer.poses[SETTINGS.display_topic] = _once(_display("violent_dash.json"))
        verdicts = wait_for(lambda: _published(peer, SETTINGS.verdict_topic), timeout=60.0)
        verdict = json.loads(verdicts[0]["data"])
        assert verdict["seq"] == 1 and verdict["error"] == "", verdict
        assert verdict["passes"] is False and verdict["retimed_passes"] is True
        assert "spill" in verdict["first_violation"], verdict  # the timing spills, not the path
        assert verdict["duration_s"] == pytest.approx(1.1) and verdict["retimed_duration_s"] > 0
        retimed = wait_for(lambda: _published(peer, SETTINGS.retimed_topic), timeout=10.0)[0]
        assert retimed["joint_names"][0] == "base_x"
        assert all(set(p["time_from_start"]) == {"sec", "nanosec"} for p in retimed["points"])
        end = retimed["points"][-1]["time_from_start"]
        assert end["sec"] + end["nanosec"] * 1e-9 == pytest.approx(
            verdict["retimed_duration_s"], abs=1e-6)
        # what was published passes the check itself, with the same cup
        again = check_trajectory(TrajectoryCheckRequest.model_validate(
            {"joint_trajectory": retimed, "cup": cup.model_dump()}), robot=robot)
        assert not again.spills
        # a plan that cannot be read: a verdict that says why, no trajectory
        peer.poses[SETTINGS.display_topic] = _once({"trajectory": [{"joint_trajectory": {
            "joint_names": ["nope"],
            "points": [{"positions": [0.0], "time_from_start": {"sec": t, "nanosec": 0}}
                       for t in (0, 1)]}}]})
        verdicts = wait_for(lambda: v if len(v := _published(peer, SETTINGS.verdict_topic)) > 1
                            else None, timeout=30.0)
        second = json.loads(verdicts[1]["data"])
        assert second["seq"] == 2 and "nope" in second["error"], second
        assert len(_published(peer, SETTINGS.retimed_topic)) == 1
    finally:
        relay.close()


@pytest.mark.slow
def test_serve_runs_the_relay_beside_the_twin(peer) -> None:
    """The relay in ``serve``, its plans answered over rosbridge and played in the 3D view."""
    env = {"SLOSHLESS_MOVEIT_RELAY__ENABLED": "true", "SLOSHLESS_ROSBRIDGE__URL": peer.url}
    with serve_running(env=env, viser_port=free_port()) as (_, http, _port):
        wait_for(lambda: peer.ops("subscribe", SETTINGS.display_topic), timeout=30.0)
        peer.poses[SETTINGS.display_topic] = _once(_display("gentle_carry.json"))
        verdicts = wait_for(lambda: _published(peer, SETTINGS.verdict_topic), timeout=60.0)
        verdict = json.loads(verdicts[0]["data"])
        assert verdict["error"] == "" and verdict["retimed_passes"] is True, verdict
        # sent before the verdict; the peer may take a moment to record it
        wait_for(lambda: _published(peer, SETTINGS.retimed_topic), timeout=5.0)
        shown = http.get("/api/trajectories/playback").json()
        assert shown["playing"] and shown["label"] == "MoveIt plan 1 (retimed)", shown
        assert shown["verdict"]["spills"] is False
        assert shown["played_s"] == pytest.approx(verdict["retimed_duration_s"] + 2.0, abs=0.01)
