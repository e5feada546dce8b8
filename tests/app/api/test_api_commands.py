"""Health, state, e-stop, reset, cup and the trajectory check through the REST API."""

from __future__ import annotations

import json

import numpy as np
from fastapi.testclient import TestClient

from sloshless.app.schemas import TelemetryFrame
from sloshless.controller.kinematics import shipped_urdf_path
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for

EXAMPLES = shipped_urdf_path().parent / "examples"


def test_health_reports_loop_bridge_and_controllers(client: TestClient) -> None:
    wait_for(lambda: client.get("/api/health").json()["loop"]["ticks"] > 5)
    h = client.get("/api/health").json()
    assert h["loop"]["running"] and h["loop"]["rate_hz"] == 100.0
    assert h["bridge"] == {"name": "fake", "connected": True, "ok": True, "message": ""}
    names = {c["name"]: c for c in h["controllers"]}
    assert {"nmpc", "baseline", "rl", "fake"} <= set(names)
    assert names["fake"]["available"]
    assert h["default_controller"] == "fake" and h["auth"] is False


def test_state_is_the_telemetry_frame(client: TestClient) -> None:
    frame = wait_for(lambda: client.get("/api/state").json())
    for key in ("t", "base", "arm", "tray", "cup", "water", "controller", "goal", "estop"):
        assert key in frame
    assert set(frame["base"]) == {"x", "y", "yaw", "v", "omega", "vy"}
    assert len(frame["arm"]["q"]) == 6 and len(frame["tray"]["quaternion"]) == 4
    # The fake robot reports joints only: the tray comes from the kinematics, the water from
    # the slosh model, the cup is unobserved.
    assert np.allclose(frame["tray"]["position"], [0.5535, -0.1376, 0.7956], atol=1e-3)
    assert frame["cup"] is None
    assert frame["water"]["spill_margin"] > 0.99


def test_state_is_the_websockets_json_text_of_its_frame(client: TestClient) -> None:
    """The route sends the frame's text as the loop encoded it, not a re-serialised model."""
    runtime = client.app.state.runtime
    for _ in range(50):  # (a new frame may come between the two reads)
        packet = runtime.latest_packet()
        body = client.get("/api/state").text
        if json.loads(body)["seq"] == packet.seq:
            break
    assert body == packet.text
    assert TelemetryFrame.model_validate_json(body).seq == packet.seq


def test_estop_brakes_aborts_and_holds(client: TestClient, bridge: FakeBridge) -> None:
    g = client.post("/api/goals", json={"position": near_goal(0.4)}).json()
    wait_for(lambda: abs(bridge.cmd.v) > 0.05 or np.abs(bridge.cmd.dq).max() > 0.05)
    r = client.post("/api/estop")
    assert r.status_code == 200 and r.json() == {"estop": True, "aborted": [g["id"]]}
    goal = client.get(f"/api/goals/{g['id']}").json()
    assert goal["status"] == "aborted" and goal["message"] == "e-stop"
    wait_for(lambda: bridge.cmd.v == 0.0 and bridge.cmd.omega == 0.0 and not np.any(bridge.cmd.dq))
    assert wait_for(lambda: client.get("/api/state").json()["estop"] is True, timeout=2.0)
    assert client.post("/api/estop/release").json() == {"estop": False, "aborted": []}
    assert client.post("/api/goals", json={"position": near_goal()}).status_code == 201


def test_release_right_after_estop_lets_the_braking_ramp_finish(client: TestClient,
                                                                 bridge: FakeBridge,
                                                                 settings) -> None:
    client.post("/api/goals", json={"position": near_goal(0.4)})
    wait_for(lambda: abs(bridge.cmd.v) > 0.05 or np.abs(bridge.cmd.dq).max() > 0.05)
    n = len(bridge.sent)
    assert client.post("/api/estop").status_code == 200
    r = client.post("/api/estop/release")  # at once, mid-ramp
    assert r.status_code == 200 and r.json()["estop"] is False
    wait_for(lambda: len(bridge.sent) > n + 20)
    sent = bridge.sent[n - 1:]
    b, dt = settings.brake, settings.control_period_s
    for prev, cmd in zip(sent, sent[1:], strict=False):  # no step larger than the ramp's
        assert abs(cmd.v - prev.v) <= b.base_linear_mps2 * dt + 1e-9
        assert abs(cmd.omega - prev.omega) <= b.base_angular_radps2 * dt + 1e-9
        assert np.abs(np.asarray(cmd.dq) - np.asarray(prev.dq)).max() <= b.arm_radps2 * dt + 1e-9


def test_reset_cancels_goals_and_restarts_the_robot(client: TestClient,
                                                    bridge: FakeBridge) -> None:
    g = client.post("/api/goals", json={"position": near_goal(0.4)}).json()
    wait_for(lambda: bridge.t > 0.3)
    r = client.post("/api/reset")
    assert r.status_code == 200
    body = r.json()
    assert body["canceled"] == [g["id"]] and body["base_pose"] == [0.0, 0.0, 0.0]
    assert client.get(f"/api/goals/{g['id']}").json()["status"] == "canceled"


def test_put_cup_applies_to_bridge_and_is_refused_during_a_goal(client: TestClient,
                                                                bridge: FakeBridge) -> None:
    cup = {"radius": 0.04, "height": 0.12, "fill_height": 0.06, "mass": 0.08, "friction": 0.6}
    r = client.put("/api/cup", json=cup)
    assert r.status_code == 200, r.text
    assert r.json()["cup"]["fill_height"] == 0.06
    assert set(r.json()["applied_to"]) >= {"bridge", "controllers"}
    assert bridge.cups[-1].radius == 0.04
    assert client.get("/api/cup").json()["cup"]["radius"] == 0.04
    client.post("/api/goals", json={"position": near_goal(0.4)})
    r = client.put("/api/cup", json={**cup, "fill_height": 0.02})
    assert r.status_code == 409
    assert client.get("/api/cup").json()["cup"]["fill_height"] == 0.06
    assert len(bridge.cups) == 1


def test_trajectory_check(client: TestClient) -> None:
    gentle = json.loads((EXAMPLES / "gentle_carry.json").read_text())
    r = client.post("/api/trajectories/check", json=gentle)
    assert r.status_code == 200, r.text
    verdict = r.json()
    assert verdict["spills"] is False and verdict["min_spill_margin"] > 0.5
    dash = json.loads((EXAMPLES / "violent_dash.json").read_text())
    verdict = client.post("/api/trajectories/check", json=dash).json()
    assert verdict["spills"] is True
    assert "spill" in [v["kind"] for v in verdict["violations"]]


def test_reset_is_refused_on_a_real_robot(settings) -> None:
    from tests.app.conftest import make_client

    class RealBridge(FakeBridge):
        name = "rosbridge"
        simulated = False

    with make_client(settings, RealBridge()) as c:
        r = c.post("/api/reset")
        assert r.status_code == 409 and "sim bridge" in r.json()["detail"]


def test_bridge_fault_aborts_the_goal(client: TestClient, bridge: FakeBridge) -> None:
    g = client.post("/api/goals", json={"position": near_goal(0.4)}).json()
    wait_for(lambda: client.get(f"/api/goals/{g['id']}").json()["status"] == "active")
    bridge.ok = False
    done = wait_for(lambda: (x := client.get(f"/api/goals/{g['id']}").json())["status"]
                    == "aborted" and x)
    assert "fake fault" in done["message"]
    h = client.get("/api/health").json()
    assert h["status"] == "degraded" and h["bridge"]["ok"] is False
    assert bridge.cmd.v == 0.0 and not np.any(bridge.cmd.dq)


def test_every_route_documents_its_response_model(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path, methods in spec["paths"].items():
        for method, op in methods.items():
            ok = op["responses"].get("200") or op["responses"].get("201")
            assert ok, (method, path)
            if "application/octet-stream" in ok["content"]:  # a file download (a recording)
                assert ok["content"]["application/octet-stream"]["schema"] == {
                    "type": "string", "format": "binary"}, (method, path)
                continue
            assert "schema" in ok["content"]["application/json"], (method, path)
            assert ok["content"]["application/json"]["schema"], (method, path)
