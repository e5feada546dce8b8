"""One loop: the same scenario through the headless runner and through ``sloshless serve`` on the
twin gives the same outcome (the low-friction bug: the service once planned with the cup's mu 0.5
on a mu 0.15 tray and slid the cup 0.118 m where the runner slid it 0.79 mm)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from sims.runner import run_scenario
from sims.scenario import load_scenario, scenarios_dir

GOAL = [2.0, 0.3, 0.8]  # low-friction's goal, as the issue sent it to the service


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def runner_result():
    return run_scenario(load_scenario(scenarios_dir() / "low-friction.yaml"))


def _serve_goal() -> tuple[dict, float, float]:
    """``(goal record, largest cup slip seen, final slip)`` of the goal sent to a real service."""
    port = _free_port()
    exe = Path(sys.executable).with_name("sloshless")
    # the service's own settings are its defaults; the NMPC code cache is the runner's (compiled
    # once by the runner fixture, so the service's first goal does not wait for gcc)
    # (and its records go to the test's data directory, never the user's)
    keep = ("SLOSHLESS_CACHE_DIR", "SLOSHLESS_DATA_DIR")
    env = {k: v for k, v in os.environ.items() if not k.startswith("SLOSHLESS_") or k in keep}
    proc = subprocess.Popen([str(exe), "serve", "--port", str(port), "--no-viewer",
                             "--scenario", "low-friction"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    http = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=180.0)
    try:
        deadline = time.monotonic() + 120.0
        while True:
            if proc.poll() is not None:
                raise AssertionError("serve exited:\n" + proc.stdout.read())
            try:
                if http.get("/api/health").status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, "service not ready"
            time.sleep(0.2)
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
    finally:
        http.close()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def test_runner_and_service_agree_on_low_friction(runner_result) -> None:
    assert tuple(runner_result.goals[0].position) == tuple(GOAL)
    rec, max_slip, final_slip = _serve_goal()
    assert runner_result.all_reached and rec["status"] == "reached", rec
    assert runner_result.max_cup_slip_m < 0.005 and max_slip < 0.005
    assert abs(max_slip - runner_result.max_cup_slip_m) < 0.001
    assert final_slip < 0.005
