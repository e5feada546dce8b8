"""The e-stop in the real service (issue 11): ``sloshless serve`` on a free port with the twin and
the NMPC; the goal [0, -1.5, 0.7], yaw -1.5, e-stopped 1 s after it started, on the first frame
from then on that drives and turns (both faster than 0.3 m/s and 0.3 rad/s). The stopping MPC
brings the robot to rest within 1.5 s (twin time) with nothing spilled or slid, never reversing
the base, and the release then succeeds."""

from __future__ import annotations

import time

import pytest

from tests.app.helpers import serve_process

pytestmark = pytest.mark.slow

GOAL = {"position": [0.0, -1.5, 0.7], "yaw": -1.5, "controller": "nmpc", "timeout_s": 30.0}
REST_SPEED, REST_RATE = 0.01, 0.02  # the loop's ReachCriteria defaults


def _at_rest(frame: dict) -> bool:
    return (abs(frame["base"]["v"]) < REST_SPEED and abs(frame["base"]["omega"]) < REST_RATE
            and frame["tray"]["speed_mps"] < REST_SPEED
            and max(abs(d) for d in frame["arm"]["dq"]) < REST_RATE)


def test_estop_during_a_turning_goal_stops_within_1_5_s_and_releases() -> None:
    with serve_process() as http:
        r = http.post("/api/goals", json=GOAL)  # pending while the NMPC is built
        assert r.status_code == 201, r.text
        goal_id = r.json()["id"]
        deadline = time.monotonic() + 300.0  # a cold NMPC code cache compiles first
        while (goal := http.get(f"/api/goals/{goal_id}").json())["status"] == "pending":
            assert time.monotonic() < deadline, "the goal never started"
            time.sleep(0.05)
        assert goal["status"] == "active", goal
        t_goal = goal["started_t"]
        # the e-stop is sent while the base drives and turns, both fast (judged on the frame
        # before the POST: on a loaded machine the POST, or a read, can take long enough for the
        # turn to end meanwhile)
        while True:
            frame = http.get("/api/state").json()
            v0, w0 = frame["base"]["v"], frame["base"]["omega"]
            if frame["t"] >= t_goal + 1.0 and abs(v0) > 0.3 and abs(w0) > 0.3:
                break
            assert frame["t"] < t_goal + 3.0, ("it never drove and turned at once", frame["base"])
            time.sleep(0.01)
        assert http.post("/api/estop").status_code == 200
        max_slip, reversed_by, rest_t = 0.0, 0.0, None
        deadline = time.monotonic() + 30.0
        while rest_t is None:
            frame = http.get("/api/state").json()
            max_slip = max(max_slip, frame["cup"]["slip_m"])
            reversed_by = max(reversed_by, -frame["base"]["v"] * (1 if v0 > 0 else -1),
                              -frame["base"]["omega"] * (1 if w0 > 0 else -1))
            if _at_rest(frame):
                rest_t = frame["t"]
            assert time.monotonic() < deadline, "never came to rest"
            time.sleep(0.02)
        # from when the loop took the e-stop (the goal aborted then; a frame read after the
        # POST can be a telemetry period or more older on a loaded machine)
        stopped = http.get(f"/api/goals/{goal_id}").json()
        assert stopped["status"] == "aborted", stopped
        assert rest_t - stopped["finished_t"] <= 1.5, (rest_t - stopped["finished_t"],
                                                       frame["base"])
        assert not frame["water"]["spilled"] and frame["water"]["spill_margin"] > 0.0
        assert max_slip < 0.005 and not frame["cup"]["fell"]
        assert reversed_by < 0.02  # the base never turned or drove back past rest
        release = http.post("/api/estop/release")
        assert release.status_code == 200, release.text
        assert http.get("/api/health").json()["estop"] is False
