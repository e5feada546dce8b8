"""``POST /api/trajectories/execute``: a trajectory that passes the check runs on the robot
through the control loop as a goal (followed, supervised, reached, its tracking in the goal's
message); one that spills, one that starts elsewhere than the robot stands, one posted while a
goal runs or during an e-stop is refused, and nothing changes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

from sloshless.controller.kinematics import default_model, shipped_urdf_path
from tests.app.helpers import serve_process, wait_for

EXAMPLES = shipped_urdf_path().parent / "examples"


def _trajectory(duration: float = 2.0, dx: float = 0.3, dq1: float = 0.2,
                n: int = 9, start_q=None) -> dict:
    """A smooth (quintic) move from the default robot's home at the origin: the base ``dx`` m
    forward (no base joints when ``dx`` is None) and joint 1 by ``dq1`` rad."""
    robot = default_model()
    q0 = np.array(robot.home if start_q is None else start_q, float)
    names = list(robot.joint_names)
    with_base = dx is not None
    points = []
    for k in range(n):
        t = duration * k / (n - 1)
        tau = t / duration
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
        q, dq, ddq = q0.copy(), np.zeros(len(q0)), np.zeros(len(q0))
        q[0] += dq1 * s
        dq[0], ddq[0] = dq1 * ds, dq1 * dds
        base = [[dx * s, 0.0, 0.0], [dx * ds, 0.0, 0.0], [dx * dds, 0.0, 0.0]] if with_base \
            else [[], [], []]
        points.append({"positions": base[0] + q.tolist(), "velocities": base[1] + dq.tolist(),
                       "accelerations": base[2] + ddq.tolist(), "time_from_start": t})
    return {"joint_names": (["base_x", "base_y", "base_yaw"] if with_base else []) + names,
            "points": points}


def _goal(client: TestClient, goal_id: str) -> dict:
    return client.get(f"/api/goals/{goal_id}").json()


def test_a_trajectory_runs_through_the_loop_as_a_goal_and_is_reached(client: TestClient) -> None:
    traj = _trajectory()
    r = client.post("/api/trajectories/execute", json=traj)
    assert r.status_code == 201, r.text
    goal = r.json()
    assert goal["status"] in ("pending", "active") and goal["controller"].startswith("trajectory")
    # the goal is where the file ends: the tray above the base moved 0.3 m forward
    done = wait_for(lambda: (g := _goal(client, goal["id"]))["status"] not in
                    ("pending", "active") and g, timeout=30.0, period=0.05)
    assert done["status"] == "reached", done
    assert "followed the 2.00 s trajectory within" in done["message"], done["message"]
    assert "(base)" in done["message"]
    state = client.get("/api/state").json()
    end = traj["points"][-1]["positions"]
    assert abs(state["base"]["x"] - end[0]) < 0.02 and abs(state["base"]["y"]) < 0.02
    assert np.max(np.abs(np.array(state["arm"]["q"]) - end[3:])) < 0.02
    # the arm alone, from where the robot now stands (no base joints: the base holds)
    arm = _trajectory(dx=None, dq1=-0.2, start_q=state["arm"]["q"])
    r = client.post("/api/trajectories/execute", json=arm)
    assert r.status_code == 201, r.text
    done = wait_for(lambda: (g := _goal(client, r.json()["id"]))["status"] not in
                    ("pending", "active") and g, timeout=30.0, period=0.05)
    assert done["status"] == "reached" and "(base)" not in done["message"], done


def test_a_trajectory_that_fails_the_check_or_cannot_start_is_refused(client: TestClient) -> None:
    before = client.get("/api/goals").json()
    dash = json.loads((EXAMPLES / "violent_dash.json").read_text())
    r = client.post("/api/trajectories/execute", json=dash)
    assert r.status_code == 422, r.text
    assert "does not pass the check" in r.text and "retime" in r.text
    # not where the robot stands: joint 2 a quarter radian off
    q = np.array(default_model().home)
    q[1] += 0.25
    r = client.post("/api/trajectories/execute", json=_trajectory(start_q=q))
    assert r.status_code == 409, r.text
    assert default_model().joint_names[1] in r.text and "plan it from where" in r.text
    r = client.post("/api/trajectories/execute", json={"joint_names": ["nope"], "points": []})
    assert r.status_code == 422
    assert client.get("/api/goals").json() == before  # nothing added


def test_no_trajectory_runs_beside_a_goal_or_during_an_estop(client: TestClient) -> None:
    g = client.post("/api/goals", json={"position": [1.0, 0.0, 0.75], "yaw": 0.0})
    assert g.status_code == 201, g.text
    r = client.post("/api/trajectories/execute", json=_trajectory())
    assert r.status_code == 409 and g.json()["id"] in r.text, r.text
    assert client.delete(f"/api/goals/{g.json()['id']}").status_code == 200
    assert client.post("/api/estop").status_code == 200
    r = client.post("/api/trajectories/execute", json=_trajectory())
    assert r.status_code == 409 and "e-stop" in r.text, r.text


@pytest.mark.slow
def test_a_trajectory_runs_on_the_twin_through_a_real_service() -> None:
    """The same through ``sloshless serve`` (the loop in its own process, the pybullet twin):
    the arm turns joint 1 by 0.2 rad and back to rest where the file ends."""
    with serve_process() as http:
        state = wait_for(lambda: http.get("/api/state").json(), timeout=30.0)
        arm = _trajectory(dx=None, dq1=0.2, start_q=state["arm"]["q"])
        r = http.post("/api/trajectories/execute", json=arm)
        assert r.status_code == 201, r.text
        done = wait_for(lambda: (g := http.get(f"/api/goals/{r.json()['id']}").json())["status"]
                        not in ("pending", "active") and g, timeout=60.0, period=0.1)
        assert done["status"] == "reached", done
        assert "followed the 2.00 s trajectory within" in done["message"], done
        q = http.get("/api/state").json()["arm"]["q"]
        assert abs(q[0] - arm["points"][-1]["positions"][0]) < 0.02, (q, done)
        print(done["message"])
