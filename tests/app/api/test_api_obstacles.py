"""``/api/obstacles`` on a real server (uvicorn on a free port, the pybullet twin as the bridge):
validated like a scenario's ``obstacles:``, applied to the twin and the controllers, streamed in
the telemetry with the clearance now; the NMPC carries the cup around one put there over REST."""

from __future__ import annotations

import json
import socket
import threading
from dataclasses import dataclass

import httpx
import pytest
import uvicorn
from websockets.sync.client import connect as ws_connect

from sloshless.app.bridges.sim import SimBridge
from sloshless.app.main import create_app
from sloshless.app.settings import Settings
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel
from tests.app.helpers import wait_for

PILLAR = {"name": "pillar", "shape": "cylinder", "radius": 0.15, "height": 2.0,
          "position": [1.6, 0.0, 0.0]}
WALKER = {"name": "walker", "shape": "cylinder", "radius": 0.25, "height": 1.8,
          "position": [2.5, 3.0, 0.0], "velocity": [0.0, -0.5, 0.0]}


@dataclass
class Served:
    url: str
    ws: str
    http: httpx.Client
    bridge: SimBridge


def _serve(controller: str):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bridge = SimBridge(RobotModel(), CupConfig())
    settings = Settings(viewer=False, controller=controller)
    app = create_app(settings, bridge_factory=lambda s, r, st: bridge, warm_controller=False)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, timeout=30.0)
    return server, thread, Served(f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}/ws/telemetry",
                                  httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60.0),
                                  bridge)


@pytest.fixture
def served():
    server, thread, s = _serve("fake")
    try:
        yield s
    finally:
        s.http.close()
        server.should_exit = True
        thread.join(timeout=10)


def test_add_list_move_delete(served):
    h = served.http
    assert h.get("/api/obstacles").json()["obstacles"] == []
    r = h.post("/api/obstacles", json=PILLAR)
    assert r.status_code == 201, r.text
    assert r.json()["applied_to"] == ["bridge", "controllers", "telemetry"]
    assert [o.name for o in served.bridge.twin.obstacles] == ["pillar"]
    r = h.post("/api/obstacles", json=WALKER)
    assert r.status_code == 201
    t_added = r.json()["t"]
    walker = r.json()["obstacles"][1]
    assert walker["launch_t"] == pytest.approx(t_added, abs=0.05)  # its motion starts now
    moved = {**PILLAR, "position": [1.6, -1.0, 0.0]}
    r = h.put("/api/obstacles/pillar", json=moved)
    assert r.status_code == 200 and r.json()["obstacles"][0]["position"] == [1.6, -1.0, 0.0]
    assert served.bridge.twin.obstacles[0].position == (1.6, -1.0, 0.0)
    assert h.delete("/api/obstacles/pillar").status_code == 200
    assert [o["name"] for o in h.get("/api/obstacles").json()["obstacles"]] == ["walker"]
    assert h.delete("/api/obstacles/pillar").status_code == 404


@pytest.mark.parametrize("body, status, needle", [
    ({**PILLAR, "height": None}, 422, "height"),
    ({**PILLAR, "colour": "red"}, 422, "colour"),
    ({**PILLAR, "position": [0.1, 0.0, 0.0]}, 422, "obstacles[0] (pillar): position: the robot "
     "is inside it now"),
    ({**PILLAR, "shape": "sphere", "height": None, "position": [1.6, 0.0, 0.0]}, 422,
     "below the floor"),
])
def test_bad_obstacles_are_refused_and_change_nothing(served, body, status, needle):
    r = served.http.post("/api/obstacles", json=body)
    assert r.status_code == status, r.text
    detail = r.json()["detail"]
    assert needle in detail and "\n" not in detail
    assert served.http.get("/api/obstacles").json()["obstacles"] == []
    assert served.bridge.twin.obstacles == ()


def test_duplicates_and_path_mismatch_are_refused(served):
    h = served.http
    assert h.post("/api/obstacles", json=PILLAR).status_code == 201
    r = h.post("/api/obstacles", json=PILLAR)
    assert r.status_code == 422 and "obstacles[1] (pillar): name: duplicate" in r.text
    r = h.put("/api/obstacles/other", json=PILLAR)
    assert r.status_code == 422 and "not the path's" in r.text
    assert len(h.get("/api/obstacles").json()["obstacles"]) == 1


def test_telemetry_streams_obstacles_moving_and_the_clearance(served):
    assert served.http.post("/api/obstacles", json=WALKER).status_code == 201
    frames = []
    with ws_connect(served.ws) as ws:
        while len(frames) < 30:
            frames.append(json.loads(ws.recv(timeout=10)))
    first, last = frames[0], frames[-1]
    (ob,) = last["obstacles"]
    assert ob["name"] == "walker" and ob["shape"] == "cylinder"
    assert ob["velocity"] == pytest.approx([0.0, -0.5, 0.0])
    assert last["obstacles"][0]["position"][1] < first["obstacles"][0]["position"][1]  # it walks
    assert last["min_clearance_m"] == ob["clearance_m"] and 1.0 < ob["clearance_m"] < 4.0


@pytest.mark.slow
def test_the_nmpc_goes_around_a_pillar_put_over_rest():
    server, thread, s = _serve("nmpc")
    try:
        assert s.http.post("/api/obstacles", json=PILLAR).status_code == 201
        r = s.http.post("/api/goals", json={"position": [3.2, 0.0, 0.75], "yaw": 0.0})
        assert r.status_code in (200, 201, 202), r.text
        gid = r.json()["id"]
        done = wait_for(lambda: (g := s.http.get(f"/api/goals/{gid}").json())["status"]
                        in ("reached", "failed", "aborted") and g, timeout=400.0, period=0.5)
        assert done["status"] == "reached", done
        m = s.bridge.twin.metrics()
        assert m.collisions == 0 and m.min_clearance_m > 0.1 and not m.spilled
    finally:
        s.http.close()
        server.should_exit = True
        thread.join(timeout=10)
