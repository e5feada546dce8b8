"""The control loop in a process of its own (``sloshless serve``, :mod:`app.runtime.process`),
against a real service: calls, errors and telemetry cross the process boundary; the loop process
brakes and exits when the API process dies."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from websockets.sync.client import connect

from sloshless.app.runtime import priority
from tests.app.helpers import child_pids, near_goal, process_alive, serve_running, wait_for


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except FileNotFoundError:
        return ""


@pytest.fixture
def service(tmp_path):
    """``sloshless serve`` with the baseline controller (nothing to compile); yields the
    process, a client and the port."""
    with serve_running("--controller", "baseline",
                       env={"SLOSHLESS_DATA_DIR": str(tmp_path)}) as served:
        yield served


def _loop_child(pid: int) -> int:
    kids = [c for c in child_pids(pid) if "spawn_main" in _cmdline(c)]
    assert kids, f"no loop process under {pid}: {[_cmdline(c) for c in child_pids(pid)]}"
    # serve's only spawned child is the loop process (the build worker is the loop's child)
    assert len(kids) == 1, [_cmdline(c) for c in kids]
    return kids[0]


def test_calls_errors_and_telemetry_cross_to_the_loop_process(service) -> None:
    proc, http, port = service
    loop_pid = _loop_child(proc.pid)
    assert loop_pid != proc.pid and process_alive(loop_pid)
    health = http.get("/api/health").json()
    assert health["loop"]["running"] and health["loop"]["ticks"] > 0
    # a domain error keeps its status and field across the pipe
    r = http.post("/api/goals", json={"position": [50.0, 0.0, 0.7]})
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["field"] == "position.0", r.text
    # a goal goes through and is reached; the records come back from the loop's goal book
    goal = http.post("/api/goals", json={"position": near_goal(), "controller": "baseline"})
    assert goal.status_code == 201, goal.text
    gid = goal.json()["id"]
    done = wait_for(lambda: (g := http.get(f"/api/goals/{gid}").json())["status"]
                    not in ("pending", "active") and g, timeout=60.0, period=0.2)
    assert done["status"] == "reached", done
    assert [g["id"] for g in http.get("/api/goals").json()] == [gid]
    # a payload change is what the next read returns (the scene refreshed at once)
    mug = {"name": "mug", "shape": "cylinder", "radius": 0.035, "height": 0.10, "mass": 0.05,
           "friction": 0.5, "position": [0.02, 0.0], "fill_height": 0.07}
    put = http.put("/api/payload", json={"objects": [mug]})
    assert put.status_code == 200, put.text
    assert [o["name"] for o in http.get("/api/payload").json()["objects"]] == ["mug"]
    # telemetry frames arrive over the WebSocket, parsed from the loop's own JSON
    with connect(f"ws://127.0.0.1:{port}/ws/telemetry") as ws:
        seqs = [json.loads(ws.recv(timeout=10.0))["seq"] for _ in range(5)]
    assert seqs == sorted(seqs) and len(set(seqs)) == 5
    state = http.get("/api/state").json()
    assert state["seq"] >= seqs[0]


def test_the_loop_process_brakes_and_exits_when_the_api_process_dies(service) -> None:
    proc, http, _ = service
    loop_pid = _loop_child(proc.pid)
    assert process_alive(loop_pid)
    proc.kill()  # SIGKILL: no orderly shutdown from the API side
    proc.wait(10)
    wait_for(lambda: not process_alive(loop_pid), timeout=30.0, period=0.1)
    out = proc.stdout.read()
    assert "the API process went away: stopping the robot" in out, out[-2000:]
    assert "robot stopped" in out, out[-2000:]


def test_a_sigterm_to_the_loop_process_stops_the_robot_and_health_says_so(service) -> None:
    proc, http, _ = service
    loop_pid = _loop_child(proc.pid)
    os.kill(loop_pid, signal.SIGTERM)
    wait_for(lambda: not process_alive(loop_pid), timeout=30.0, period=0.1)
    h = wait_for(lambda: (r := http.get("/api/health")).status_code == 503 and r.json(),
                 timeout=10.0, period=0.1)
    assert h["loop"]["running"] is False
    assert "exited" in h["bridge"]["message"], h
    r = http.post("/api/goals", json={"position": near_goal()})
    assert r.status_code == 503, r.text


def _thread_niceness(pid: int) -> dict[str, int]:
    """The niceness of each thread of process ``pid`` (by name and id, ``/proc``)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        stat = (task / "stat").read_text()
        name, rest = stat[stat.index("(") + 1:stat.rindex(")")], stat[stat.rindex(")") + 2:]
        out[f"{name}/{task.name}"] = int(rest.split()[16])
    return out


def test_every_thread_of_the_loop_process_runs_at_the_loop_niceness(tmp_path) -> None:
    """(Nicer than the test here: permitted without privileges.) The threads that answer the
    API's calls run at the loop's priority too, so an e-stop never waits behind the loop for the
    CPU; the API process runs at its own (``api_niceness``). (With ``loop_scheduling`` other:
    with fifo the threads are real-time tasks, whose niceness does not count.)"""
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    want = min(mine + 4, 19)
    api_want = min(mine + 2, 19)
    with serve_running("--controller", "baseline",
                       env={"SLOSHLESS_DATA_DIR": str(tmp_path),
                            "SLOSHLESS_LOOP_NICENESS": str(want),
                            "SLOSHLESS_LOOP_SCHEDULING": "other",
                            "SLOSHLESS_API_NICENESS": str(api_want)}) as (proc, http, _):
        assert http.post("/api/goals", json={"position": near_goal(),
                                             "controller": "baseline"}).status_code == 201
        loop = _thread_niceness(_loop_child(proc.pid))
        api = _thread_niceness(proc.pid)
    assert len(loop) > 3 and set(loop.values()) == {want}, loop
    assert set(api.values()) == {api_want}, api


def _policies(pid: int) -> dict[int, tuple[bool, int]]:
    """``tid -> (SCHED_FIFO?, real-time priority)`` of every thread of process ``pid``."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out[int(task.name)] = (priority.is_realtime(int(task.name)),
                                   os.sched_getparam(int(task.name)).sched_priority)
        except OSError:
            continue  # ended meanwhile
    return out


def test_with_fifo_the_loop_its_threads_and_the_twin_are_realtime_and_the_rest_ordinary(
        tmp_path) -> None:
    """The loop's thread at ``loop_rt_priority``, the twin's process one below, the loop
    process's other Python threads two below (they share its interpreter lock); the API
    process, the build and plan workers ordinary tasks."""
    if not priority.run_realtime(1):  # (this test's own thread, put back below)
        pytest.skip("this machine does not permit SCHED_FIFO (no CAP_SYS_NICE, rtprio 0)")
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    with serve_running("--scenario", "straight-2m",
                       env={"SLOSHLESS_DATA_DIR": str(tmp_path),
                            "SLOSHLESS_LOOP_RT_PRIORITY": "40"}) as (proc, http, _):
        assert http.get("/api/health").json()["loop"]["scheduling"] == "fifo"
        loop_pid = _loop_child(proc.pid)
        wait_for(lambda: sum(p == (True, 38) for p in _policies(loop_pid).values()) >= 3,
                 timeout=10.0)  # promoted once a second
        loop = _policies(loop_pid)
        assert sum(p == (True, 40) for p in loop.values()) == 1, loop
        assert set(loop.values()) <= {(True, 40), (True, 38), (False, 0)}, loop
        kids = {c: _cmdline(c) for c in child_pids(loop_pid)}
        # (a process's main thread is the one whose id is the process's)
        twin = [c for c in kids if _policies(c).get(c) == (True, 39)]
        assert len(twin) == 1, {c: _policies(c) for c in kids}
        others = [c for c in kids if c not in twin]
        assert others, kids  # the build worker at least (the NMPC's warm-up)
        for c in others:
            assert not any(rt for rt, _ in _policies(c).values()), (kids[c], _policies(c))
        assert not any(rt for rt, _ in _policies(proc.pid).values())
