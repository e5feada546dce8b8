"""One loop: the same scenario through the headless runner and through ``sloshless serve`` on the
twin gives the same outcome (the low-friction bug: the service once planned with the cup's mu 0.5
on a mu 0.15 tray and slid the cup 0.118 m where the runner slid it 0.79 mm)."""

from __future__ import annotations

import time

import pytest

from sims.runner import run_scenario
from sims.scenario import load_scenario, scenarios_dir
from tests.app.helpers import serve_process

GOAL = [2.0, 0.3, 0.8]  # low-friction's goal, as the issue sent it to the service


@pytest.fixture(scope="module")
def runner_result():
    return run_scenario(load_scenario(scenarios_dir() / "low-friction.yaml"))


def _serve_goal() -> tuple[dict, float, float]:
    """``(goal record, largest cup slip seen, final slip)`` of the goal sent to a real service."""
    # the service's own settings are its defaults; the NMPC code cache is the runner's (compiled
    # once by the runner fixture, so the service's first goal does not wait for gcc)
    # (and its records go to the test's data directory, never the user's)
    with serve_process("--scenario", "low-friction") as http:
        r = http.post("/api/goals", json={"position": GOAL, "yaw": 0.0, "timeout_s": 25.0})
        assert r.status_code == 201, r.text
        gid = r.json()["id"]
        max_slip = 0.0
        deadline = time.monotonic() + 120.0
        while True:
            frame = http.get("/api/state").json()
            max_slip = max(max_slip, frame["objects"][0]["slip_m"] or 0.0)
            rec = http.get(f"/api/goals/{gid}").json()
            if rec["status"] not in ("pending", "active"):
                break
            assert time.monotonic() < deadline, f"goal still {rec['status']}"
            time.sleep(0.05)
        time.sleep(0.5)  # the hold after arrival, as the runner watches it
        final = http.get("/api/state").json()["objects"][0]["slip_m"]
        return rec, max(max_slip, final), final


def test_runner_and_service_agree_on_low_friction(runner_result) -> None:
    assert tuple(runner_result.goals[0].position) == tuple(GOAL)
    rec, max_slip, final_slip = _serve_goal()
    assert runner_result.all_reached and rec["status"] == "reached", rec
    assert runner_result.max_cup_slip_m < 0.005 and max_slip < 0.005
    assert abs(max_slip - runner_result.max_cup_slip_m) < 0.001
    assert final_slip < 0.005
