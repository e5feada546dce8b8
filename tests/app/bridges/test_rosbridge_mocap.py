"""Motion capture through the service: the project's rosbridge v2 peer publishes
``geometry_msgs/PoseStamped`` on ``/vrpn_client_node/<name>/pose`` as vrpn_client_ros does; the
service (real WebSocket, the real runtime) shows the tracked obstacles in ``/api/obstacles`` and
the telemetry with their estimated velocity, feeds them to the controller, and reports each
track in ``/api/health``: ok, stale when it stops, missing when never heard, the reason of bad
poses. Nothing holds the robot or crashes."""

from __future__ import annotations

import math
import time

import pytest
from fastapi.testclient import TestClient

from sloshless.app.main import create_app
from sloshless.app.settings import MocapSettings, RosbridgeSettings, Settings
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller import registry
from tests.app.fakes import ResolvedRateController
from tests.app.helpers import wait_for
from tests.app.rosbridge_peer import RosbridgePeer, pose_stamped

WALKER_V = (0.4, -0.3, 0.0)  # m/s


class ObstacleRecorder(ResolvedRateController):
    """The test controller, keeping the obstacles it is fed each tick (as the NMPC is)."""

    fed: list = []

    def set_obstacles(self, obstacles) -> None:
        ObstacleRecorder.fed = list(obstacles)


def _walker(t0: float):
    """A person 4 m away walking at WALKER_V, helmet marker 1.8 m up."""
    def pose(t: float) -> dict:
        dt = t - t0
        return pose_stamped(t, (4.0 + WALKER_V[0] * dt, 2.0 + WALKER_V[1] * dt, 1.8))
    return pose


def _track(client: TestClient, name: str) -> dict:
    return next(t for t in client.get("/api/health").json()["mocap"] if t["name"] == name)


def _fed(client: TestClient, ready) -> list:
    """What the controller is fed once ``ready(fed)``: it is stepped (fed) while it has a goal
    or holds after one; a goal aborted meanwhile (a watchdog trip on a loaded machine drops the
    controller) is posted again. The first goal builds the NMPC (compiled first on a cold cache:
    a minute or more on a loaded 2-core machine)."""
    def check():
        if ObstacleRecorder.fed and ready(ObstacleRecorder.fed):
            return ObstacleRecorder.fed
        ObstacleRecorder.fed = []
        frame = client.get("/api/state").json()
        if frame["controller"]["name"] is None:
            p = frame["tray"]["position"]
            client.post("/api/goals", json={"position": [p[0] + 0.05, p[1], p[2] - 0.02]})
        return None
    return wait_for(check, timeout=180.0, period=0.1)


def _obstacle(client: TestClient, name: str) -> dict | None:
    return next((o for o in client.get("/api/obstacles").json()["obstacles"]
                 if o["name"] == name), None)


@pytest.fixture
def robot():
    p = RosbridgePeer().start()
    p.q, p.dq = list(kin.HOME_Q), [0.0] * 6
    p.pose, p.twist = (0.0, 0.0, 0.0), (0.0, 0.0)
    p.integrate = True
    yield p
    p.stop()


@pytest.fixture
def service(robot: RosbridgePeer, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setitem(registry.CONTROLLERS, "recorder",
                        f"{__name__}:{ObstacleRecorder.__name__}")
    ObstacleRecorder.fed = []
    t0 = time.time()
    robot.poses["/vrpn_client_node/walker/pose"] = _walker(t0)
    robot.poses["/vrpn_client_node/nan/pose"] = lambda t: pose_stamped(t, (1.0, math.nan, 1.0))
    robot.poses["/vrpn_client_node/garbage/pose"] = lambda t: ["not", "a", "pose"]
    robot.poses["/vrpn_client_node/elsewhere/pose"] = lambda t: pose_stamped(
        t, (3.0, -3.0, 1.0), frame_id="map")
    mocap = MocapSettings(obstacles=[
        {"name": "walker", "shape": "cylinder", "radius": 0.25, "height": 1.8,
         "offset": [0.0, 0.0, -1.8]},
        *({"name": n, "shape": "sphere", "radius": 0.11}
          for n in ("ghost", "nan", "garbage", "elsewhere"))])
    s = Settings(viewer=False, controller="recorder", bridge="rosbridge",
                 rosbridge=RosbridgeSettings(url=robot.url, connect_timeout_s=3.0,
                                             watchdog_s=0.5, mocap=mocap))
    with TestClient(create_app(s, warm_controller=False)) as client:
        wait_for(lambda: client.get("/api/state").status_code == 200)
        yield client


def test_tracked_obstacles_reach_obstacles_telemetry_controller_and_health(
        service: TestClient, robot: RosbridgePeer) -> None:
    subscribed = {m["topic"]: m["type"] for m in robot.ops("subscribe")}
    assert subscribed["/vrpn_client_node/walker/pose"] == "geometry_msgs/PoseStamped"
    assert "/vrpn_client_node/ghost/pose" in subscribed

    # the walker: in /api/obstacles with its estimated velocity, on the floor (the offset)
    walker = wait_for(lambda: (o := _obstacle(service, "walker")) and o["velocity"] and o)
    assert walker["velocity"] == pytest.approx(WALKER_V, abs=0.02)
    assert walker["shape"] == "cylinder" and walker["position"][2] == 0.0
    assert walker["position"][0] > 4.0 and walker["launch_t"] <= service.get(
        "/api/obstacles").json()["t"]
    # the frame is encoded at the telemetry rate in the loop's process: it may show the walker
    # a period before its velocity is estimated
    frame = wait_for(lambda: (f := service.get("/api/state").json())["obstacles"]
                     and any(f["obstacles"][0]["velocity"]) and f)
    (drawn,) = frame["obstacles"]  # the bad and the missing ones are no obstacles
    assert drawn["name"] == "walker" and drawn["velocity"] == pytest.approx(WALKER_V, abs=0.02)
    assert drawn["clearance_m"] > 3.0 and frame["min_clearance_m"] == drawn["clearance_m"]

    # the controller is fed the tracked walker as observed now: moving at its velocity
    fed = _fed(service, lambda fed: True)
    assert [o.name for o in fed] == ["walker"]
    assert fed[0].velocity == pytest.approx(WALKER_V, abs=0.02) and not fed[0].ballistic

    # health: one entry per track, with why the bad ones are refused; the robot is not held
    h = service.get("/api/health").json()
    tracks = {t["name"]: t for t in h["mocap"]}
    assert list(tracks) == ["walker", "ghost", "nan", "garbage", "elsewhere"]
    assert tracks["walker"]["state"] == "ok" and tracks["walker"]["rate_hz"] > 0.0
    assert tracks["walker"]["received"] > 0 and tracks["walker"]["age_s"] >= 0.0
    assert tracks["ghost"] == {"name": "ghost", "topic": "/vrpn_client_node/ghost/pose",
                               "state": "missing", "age_s": None, "rate_hz": 0.0,
                               "received": 0, "rejected": 0, "ballistic": False, "message": ""}
    for name, why in [("nan", "bad pose: position.y is not finite"),
                      ("garbage", "bad pose: the message is list, not an object"),
                      ("elsewhere", "frame 'map' is not the world frame 'world'")]:
        assert tracks[name]["state"] == "missing" and tracks[name]["rejected"] > 0
        assert tracks[name]["message"].startswith(why), tracks[name]
    assert h["status"] == "degraded" and h["bridge"]["ok"] and h["loop"]["running"]

    # the REST cannot move or remove a tracked obstacle: its poses place it
    body = {"name": "walker", "shape": "sphere", "radius": 0.2, "position": [0, 5, 1]}
    r = service.put("/api/obstacles/walker", json=body)
    assert r.status_code == 409 and "tracked by motion capture" in r.text
    assert service.delete("/api/obstacles/ghost").status_code == 409
    assert service.post("/api/obstacles", json={**body, "name": "ghost"}).status_code == 409
    ok = service.post("/api/obstacles", json={**body, "name": "crate"})
    assert ok.status_code == 201 and {o["name"] for o in ok.json()["obstacles"]} == {
        "walker", "crate"}

    # the walker stops being published: stale, kept where it was, no longer moving, growing
    del robot.poses["/vrpn_client_node/walker/pose"]
    stale = wait_for(lambda: (t := _track(service, "walker"))["state"] == "stale" and t)
    assert stale["rate_hz"] == 0.0 and stale["age_s"] > 0.25
    kept = wait_for(lambda: (o := _obstacle(service, "walker"))["radius"] > 0.3 and o)
    assert kept["velocity"] is None and kept["position"][0] > 4.0
    assert {o["name"] for o in service.get("/api/state").json()["obstacles"]} == {
        "walker", "crate"}
    fed = _fed(service, lambda fed: len(fed) == 2)
    assert [o.name for o in fed] == ["walker", "crate"]
    assert fed[0].velocity is None and fed[0].radius > 0.3
    h = service.get("/api/health").json()
    assert h["loop"]["running"] and h["bridge"]["ok"]  # nothing crashed, nothing held

    # it comes back: ok again, moving
    robot.poses["/vrpn_client_node/walker/pose"] = _walker(time.time())
    back = wait_for(lambda: (o := _obstacle(service, "walker"))["velocity"] and
                    o["radius"] == 0.25 and o)
    assert back["velocity"] == pytest.approx(WALKER_V, abs=0.02)
    assert wait_for(lambda: _track(service, "walker")["state"] == "ok")
