"""Goals through the REST API on a fake robot: post, list, get, cancel, preempt, queue, reach."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.app.helpers import near_goal, process_alive, serve_process, wait_for


def _status(client: TestClient, goal_id: str) -> str:
    return client.get(f"/api/goals/{goal_id}").json()["status"]


def test_post_goal_is_created_and_reached(client: TestClient) -> None:
    r = client.post("/api/goals", json={"position": near_goal(), "yaw": 0.1})
    assert r.status_code == 201
    body = r.json()
    assert body["status"] in ("pending", "active")
    assert body["controller"] == "fake" and body["position"] == near_goal()
    done = wait_for(lambda: (g := client.get(f"/api/goals/{body['id']}").json())["status"]
                    not in ("pending", "active") and g)
    assert done["status"] == "reached", done
    assert done["distance_m"] < 0.03
    assert done["finished_t"] >= done["started_t"] >= done["created_t"]
    # the frame follows within a telemetry period or two (it is encoded at the telemetry rate,
    # in the loop's process)
    assert wait_for(lambda: client.get("/api/state").json()["goal"]
                    == {"id": body["id"], "status": "reached"}, timeout=2.0)


def test_new_goal_preempts_unless_queued(client: TestClient) -> None:
    g1 = client.post("/api/goals", json={"position": near_goal(0.3)}).json()
    g2 = client.post("/api/goals", json={"position": near_goal(0.2), "queue": True}).json()
    assert g2["status"] == "pending"
    g3 = client.post("/api/goals", json={"position": near_goal(0.1)}).json()
    goals = {g["id"]: g for g in client.get("/api/goals").json()}
    assert goals[g1["id"]]["status"] == "canceled"
    assert goals[g2["id"]]["status"] == "canceled"
    assert "preempted by " + g3["id"] in goals[g1["id"]]["message"]
    assert wait_for(lambda: _status(client, g3["id"]) == "reached")


def test_queued_goals_run_in_order(client: TestClient) -> None:
    a = client.post("/api/goals", json={"position": near_goal(0.1)}).json()
    b = client.post("/api/goals", json={"position": near_goal(0.15), "queue": True}).json()
    wait_for(lambda: _status(client, a["id"]) == "reached")
    assert wait_for(lambda: _status(client, b["id"]) == "reached")
    ga, gb = client.get(f"/api/goals/{a['id']}").json(), client.get(f"/api/goals/{b['id']}").json()
    assert gb["started_t"] >= ga["finished_t"]


def test_cancel_active_goal(client: TestClient) -> None:
    g = client.post("/api/goals", json={"position": near_goal(0.4)}).json()
    wait_for(lambda: _status(client, g["id"]) == "active")
    r = client.delete(f"/api/goals/{g['id']}")
    assert r.status_code == 200 and r.json()["status"] == "canceled"
    again = client.delete(f"/api/goals/{g['id']}")
    assert again.status_code == 409 and "already canceled" in again.json()["detail"]


def test_unknown_goal_is_404(client: TestClient) -> None:
    for method in ("get", "delete"):
        r = getattr(client, method)("/api/goals/nope")
        assert r.status_code == 404
        assert "nope" in r.json()["detail"]


def test_timeout_fails_the_goal(client: TestClient) -> None:
    g = client.post("/api/goals", json={"position": near_goal(0.4), "timeout_s": 0.2}).json()
    done = wait_for(lambda: (x := client.get(f"/api/goals/{g['id']}").json())["status"]
                    == "failed" and x)
    assert done["reason"] == "timeout"


def test_list_goals_oldest_first(client: TestClient) -> None:
    ids = [client.post("/api/goals", json={"position": near_goal(0.05 * k), "queue": True})
           .json()["id"] for k in range(1, 4)]
    assert [g["id"] for g in client.get("/api/goals").json()] == ids


def test_yaw_is_judged_only_for_controllers_that_control_it(client: TestClient) -> None:
    """A position-only controller's goal is reached with its yaw 0.6 rad off; the same motion
    under a controller that claims the yaw is not."""
    yaw_off = {"position": near_goal(0.1), "yaw": 0.6}
    judged = client.post("/api/goals", json={**yaw_off, "controller": "fake-position-yaw"}).json()
    wait_for(lambda: (client.get(f"/api/goals/{judged['id']}").json()["distance_m"] or 1) < 0.005)
    time.sleep(1.0)  # five times the settle time (0.2 s) at the goal's position
    assert _status(client, judged["id"]) == "active"
    client.delete(f"/api/goals/{judged['id']}")
    free = client.post("/api/goals", json={**yaw_off, "controller": "fake-position"}).json()
    assert wait_for(lambda: _status(client, free["id"]) == "reached")


def _compilers_in(path) -> list[str]:
    """The command lines of the running processes that name ``path`` (a build's compilers)."""
    out = []
    for proc in Path("/proc").iterdir():
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if str(path) in cmd and process_alive(int(proc.name)):
            out.append(cmd)
    return out


@pytest.mark.slow
def test_a_goal_on_a_cold_cache_is_answered_at_once_while_its_controller_builds(
        tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A new user's first goal: nothing compiled yet (an empty NMPC code cache). The POST is
    answered at once with the goal pending (and so are the goals posted after it); telemetry
    says the controller is being prepared; the loop keeps its rate during the build; the goal
    is canceled at once while it waits; and a service stopped mid-build leaves no compiler
    running. (That a goal is reached once its controller is built, by the build worker or by
    ``sloshless prepare``, every NMPC test of a cold run shows: CI runs from an empty cache.)"""
    cache = tmp_path / "cold-cache"
    monkeypatch.setenv("SLOSHLESS_CACHE_DIR", str(cache))
    goal_json = {"position": [1.0, 0.0, 0.75], "yaw": 0.0, "timeout_s": 20.0}
    with serve_process() as http:
        t0 = time.perf_counter()
        r = http.post("/api/goals", json=goal_json)
        answered_s = time.perf_counter() - t0
        assert r.status_code == 201, r.text
        goal = r.json()
        assert goal["status"] == "pending" and answered_s < 0.5, (goal, answered_s)
        seen = wait_for(lambda: http.get("/api/state").json()["controller"]["preparing"],
                        timeout=30.0)
        assert seen == "nmpc"
        # the build (CasADi and gcc, tens of seconds) runs in the worker process: the loop keeps
        # ticking at its rate meanwhile (it ran at 20-50 Hz when the build shared its process)
        t0, ticks0 = time.perf_counter(), http.get("/api/health").json()["loop"]["ticks"]
        time.sleep(5.0)
        health = http.get("/api/health").json()
        rate = (health["loop"]["ticks"] - ticks0) / (time.perf_counter() - t0)
        assert http.get("/api/state").json()["controller"]["preparing"] == "nmpc"  # still
        assert rate > 0.6 * health["loop"]["rate_hz"], (rate, health["loop"])
        # goals posted meanwhile are answered within 100 ms (the median of five: the machine
        # is shared)
        posts = []
        for _ in range(5):
            t1 = time.perf_counter()
            r = http.post("/api/goals", json=goal_json)
            posts.append(time.perf_counter() - t1)
            assert r.status_code == 201 and r.json()["status"] == "pending", r.text
            time.sleep(0.2)
        assert sorted(posts)[2] < 0.1 and max(posts) < 0.5, posts
        last = r.json()["id"]
        first = http.get(f"/api/goals/{goal['id']}").json()
        assert first["status"] == "canceled" and "preempted" in first["message"], first
        r = http.delete(f"/api/goals/{last}")
        assert r.status_code == 200 and r.json()["status"] == "canceled", r.text
        # stopped while gcc compiles the NMPC (after CasADi's graph: seconds more)
        assert wait_for(lambda: _compilers_in(cache), timeout=300.0, period=0.2)
    assert wait_for(lambda: not _compilers_in(cache), timeout=10.0), _compilers_in(cache)
