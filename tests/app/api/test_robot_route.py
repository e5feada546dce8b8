"""``GET /api/robot`` on a real server (uvicorn on a free port, the fake bridge): the default
robot's name, base, joints with limits, tray; in the OpenAPI spec; behind the token."""

from __future__ import annotations

import math
import socket
import threading

import httpx
import pytest
import uvicorn

from sloshless.app.main import create_app
from sloshless.app.settings import Settings
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.robot_description import default_robot_description
from sloshless.controller.tray_workspace import tray_workspace
from tests.app.conftest import make_client
from tests.app.fakes import FakeBridge
from tests.app.helpers import HOME_TRAY, wait_for


@pytest.fixture
def served(settings: Settings, bridge: FakeBridge):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(settings, bridge_factory=lambda s, r, st: bridge, warm_controller=False)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, timeout=30.0)
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0) as http:
            yield http
    finally:
        server.should_exit = True
        thread.join(10)


def test_the_default_robot_is_described(served: httpx.Client) -> None:
    r = served.get("/api/robot")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["name"] == "jackal-j2n6s300"
    assert body["base"]["kind"] == "diff_drive"
    assert body["base"]["limits"]["speed"] == {"linear": 1.9, "angular": 2.5}
    arm = body["arm"]
    assert (arm["root_link"], arm["tip_link"], arm["n_joints"]) == (
        "j2n6s300_link_base", "j2n6s300_end_effector", 6)
    assert [j["name"] for j in arm["joints"]] == list(kin.ARM_JOINTS)
    assert [j["home"] for j in arm["joints"]] == list(kin.HOME_Q)
    assert [j["continuous"] for j in arm["joints"]] == [True, False, False, True, True, True]
    j2 = arm["joints"][1]
    assert (j2["lower"], j2["upper"]) == pytest.approx((math.radians(47), math.radians(313)))
    assert arm["joints"][0]["lower"] is None
    assert [j["velocity"] for j in arm["joints"]] == pytest.approx(kin.VELOCITY_LIMITS)
    tray = body["tray"]
    assert tray["at_home"]["position_m"] == pytest.approx(HOME_TRAY, abs=1e-4)
    # robot.yaml's tray angles (6 decimals), as the model has them: level to 2e-5 deg
    assert tray["tilt_at_home_deg"] == pytest.approx(0.0, abs=1e-4)
    box = tray_workspace(default_robot_description())
    assert (tray["reach"]["lower_m"], tray["reach"]["upper_m"]) == (list(box.lower),
                                                                    list(box.upper))
    assert body["spheres"] == 5 and body["warnings"] == []  # the chassis's two, its file's three


def test_the_route_is_in_the_openapi_spec(served: httpx.Client) -> None:
    spec = served.get("/openapi.json").json()
    op = spec["paths"]["/api/robot"]["get"]
    assert op["responses"]["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/RobotResponse"}
    assert {"401", "503"} <= set(op["responses"])
    joint = spec["components"]["schemas"]["RobotJointInfo"]["properties"]
    assert "rad/s" in joint["velocity"]["description"]


def test_the_route_needs_the_token(settings: Settings) -> None:
    secured = settings.model_copy(update={"token": Settings(token="robot-token-1").token})
    with make_client(secured, FakeBridge()) as client:
        assert client.get("/api/robot").status_code == 401
        r = client.get("/api/robot", headers={"Authorization": "Bearer robot-token-1"})
        assert r.status_code == 200 and r.json()["arm"]["n_joints"] == 6


@pytest.mark.slow
def test_serve_drives_the_robot_its_robot_file_names() -> None:
    """``serve --robot`` with the Kinova Gen3 (7 joints) on the Jackal: GET /api/robot
    describes it, the twin and telemetry carry its 7 joints at its home, and a goal is reached
    with the baseline controller."""
    from sloshless.controller.robot_description import ROBOTS_DIR, load_robot_description
    from tests.app.helpers import serve_process, wait_for

    gen3 = load_robot_description(ROBOTS_DIR / "jackal-gen3.yaml")
    with serve_process("--robot", str(ROBOTS_DIR / "jackal-gen3.yaml"),
                       "--controller", "baseline") as http:
        desc = http.get("/api/robot").json()
        assert desc["name"] == "jackal-gen3" and len(desc["arm"]["joints"]) == 7, desc
        state = wait_for(lambda: http.get("/api/state").json(), timeout=30.0)
        assert state["arm"]["q"] == pytest.approx(list(gen3.home), abs=1e-3)
        tray = state["tray"]["position"]
        goal = [tray[0] + 0.3, tray[1], tray[2]]
        r = http.post("/api/goals", json={"position": goal, "yaw": 0.0})
        assert r.status_code == 201, r.text
        done = wait_for(lambda: (g := http.get(f"/api/goals/{r.json()['id']}").json())["status"]
                        not in ("pending", "active") and g, timeout=120.0, period=0.2)
        assert done["status"] == "reached", done
