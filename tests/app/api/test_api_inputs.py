"""Bad input gets a 4xx naming the field and the reason, never a 500, and changes nothing."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from tests.app.helpers import near_goal


def _post_raw(client: TestClient, path: str, text: str, method: str = "post"):
    return client.request(method.upper(), path, content=text.encode(),
                          headers={"content-type": "application/json"})


def _snapshot(client: TestClient) -> tuple:
    return (json.dumps(client.get("/api/goals").json()), json.dumps(client.get("/api/cup").json()),
            client.get("/api/health").json()["estop"])


BAD_GOALS = [
    ('{"position": [1.0, 0.0, NaN]}', "position.2", "finite"),
    ('{"position": [1.0, 0.0, Infinity]}', "position.2", "finite"),
    ('{"position": [1.0, 0.0, -Infinity]}', "position.2", "finite"),
    ('{"position": [1.0, 0.0, 0.7], "yaw": NaN}', "yaw", "finite"),
    ('{"position": [1.0, "0", 0.7]}', "position.1", "number"),
    ('{"position": [1.0, null, 0.7]}', "position.1", "number"),
    ('{"position": "here"}', "position", "list"),
    ('{"position": [1.0, 0.0]}', "position", "at least 3"),
    ('{"position": [1.0, 0.0, 0.7, 1.0]}', "position", "at most 3"),
    ('{"position": [1.0, 0.0, 0.7], "colour": "red"}', "colour", "not permitted"),
    ('{"yaw": 0.1}', "position", "required"),
    ('{"position": [1.0, 0.0, 0.7], "timeout_s": 0}', "timeout_s", "greater than 0"),
    ('{"position": [1.0, 0.0, 0.7], "queue": 1}', "queue", "boolean"),
    ('[1, 2, 3]', "body", ""),
    ('{"position": [50.0, 0.0, 0.7]}', "position.0", "outside the arena"),
    ('{"position": [0.0, -11.0, 0.7]}', "position.1", "outside the arena"),
    ('{"position": [1.0, 0.0, 2.5]}', "position.2", "above the arm's reach"),
    ('{"position": [1.0, 0.0, -0.1]}', "position.2", "below the ground"),
    ('{"position": [1.0, 0.0, 0.004]}', "position.2", "underside below the floor"),
    ('{"position": [0.0, 0.0, 0.0]}', "position", "inside the robot's base"),
    ('{"position": [0.2, -0.1, 0.25]}', "position", "inside the robot's base"),
    ('{"position": [1.0, 0.0, 0.7], "controller": "ppo"}', "controller", "unknown controller"),
    ('{"position": [1.0, 0.0, 0.7], "controller": 3}', "controller", "string"),
]


@pytest.mark.parametrize("text, field, reason", BAD_GOALS, ids=[b[0] for b in BAD_GOALS])
def test_bad_goal_is_rejected_naming_the_field(client: TestClient, text: str, field: str,
                                               reason: str) -> None:
    before = _snapshot(client)
    r = _post_raw(client, "/api/goals", text)
    assert r.status_code == 422, r.text
    body = r.json()
    fields = [e["field"] for e in body["errors"]]
    assert field in fields, body
    assert reason in body["detail"], body
    assert _snapshot(client) == before


def test_oversize_body_is_413_and_changes_nothing(client: TestClient, settings) -> None:
    before = _snapshot(client)
    pad = " " * (settings.max_body_bytes + 10)
    r = _post_raw(client, "/api/goals", '{"position": [1.0, 0.0, 0.7]}' + pad)
    assert r.status_code == 413
    assert "exceeds the limit" in r.json()["detail"]
    assert _snapshot(client) == before


def test_oversize_streamed_body_without_length_is_413(client: TestClient, settings) -> None:
    def chunks():
        yield b'{"position": [1.0, 0.0, 0.7], "pad": "'
        for _ in range(settings.max_body_bytes // 1000 + 2):
            yield b"x" * 1000
        yield b'"}'

    r = client.post("/api/goals", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


@pytest.mark.parametrize("text, field", [
    ('{"fill_height": NaN}', "fill_height"),
    ('{"radius": -0.01}', "radius"),
    ('{"radius": "wide"}', "radius"),
    ('{"radius": "0.04"}', "radius"),
    ('{"fill_height": true}', "fill_height"),
    ('{"height": 0.1, "fill_height": 0.12}', "body"),
    ('{"friction": Infinity}', "friction"),
    ('{"lid": true}', "lid"),
    ('{"radius": 0.09, "height": 0.14, "fill_height": 1e-275}', "fill_height"),  # was a 500
])
def test_bad_cup_is_rejected_and_changes_nothing(client: TestClient, text: str,
                                                 field: str) -> None:
    before = _snapshot(client)
    r = _post_raw(client, "/api/cup", text, method="put")
    assert r.status_code == 422, r.text
    assert field in [e["field"] for e in r.json()["errors"]] or field == "body"
    assert _snapshot(client) == before


def test_deeply_nested_json_names_the_body_and_changes_nothing(client: TestClient) -> None:
    before = _snapshot(client)
    for path in ("/api/goals", "/api/trajectories/check"):
        r = _post_raw(client, path, "[" * 100_000 + "]" * 100_000)
        assert r.status_code == 400, r.text
        assert r.json()["errors"][0]["field"] == "body" and "JSON" in r.json()["detail"]
    assert _snapshot(client) == before


def test_bad_trajectory_is_422(client: TestClient) -> None:
    r = client.post("/api/trajectories/check", json={"joint_names": ["base_x"], "points": []})
    assert r.status_code == 422
    assert r.json()["errors"]
    r = _post_raw(client, "/api/trajectories/check",
                  '{"joint_names": ["base_x"], "points": [{"positions": [NaN], '
                  '"time_from_start": {"secs": 0, "nsecs": 0}}]}')
    assert r.status_code == 422


def test_unknown_route_and_method_are_json(client: TestClient) -> None:
    r = client.get("/api/nothing")
    assert r.status_code == 404 and "detail" in r.json()
    r = client.put("/api/goals")
    assert r.status_code == 405 and "detail" in r.json()


@pytest.mark.parametrize("method, path, allow", [
    ("PUT", "/api/goals", "GET, POST"), ("PATCH", "/api/goals/g1", "DELETE, GET"),
    ("GET", "/api/estop", "POST"), ("DELETE", "/api/health", "GET"),
    ("OPTIONS", "/api/payload", "GET, PUT"), ("HEAD", "/api/reset", "POST")])
def test_a_method_a_path_does_not_serve_is_405_with_its_allow(client: TestClient, method: str,
                                                              path: str, allow: str) -> None:
    r = client.request(method, path)
    assert r.status_code == 405, r.text
    assert r.headers["allow"] == allow
    if method != "HEAD":
        assert r.json()["detail"] == f"{method} is not allowed on {path}; allowed: {allow}"
    assert client.post("/", json={}).headers["allow"] == "GET, HEAD"  # the page: static files


@pytest.mark.parametrize("text", ['{"position": [1.0, 0.0, 0.7]', "{'position': []}", "nan",
                                  '{"position": [1, 2, 3]} trailing'])
def test_a_body_that_is_not_json_is_400_naming_the_body(client: TestClient, text: str) -> None:
    before = _snapshot(client)
    for path, method in (("/api/goals", "post"), ("/api/payload", "put"), ("/api/cup", "put"),
                         ("/api/trajectories/check", "post")):
        r = _post_raw(client, path, text, method=method)
        assert r.status_code == 400, (path, r.text)
        assert r.json()["errors"][0]["field"] == "body"
        assert r.json()["detail"].startswith("body: invalid JSON")
    assert _snapshot(client) == before


def test_openapi_lists_the_400_and_explains_delete(client: TestClient) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for path, method in (("/api/goals", "post"), ("/api/payload", "put"), ("/api/cup", "put"),
                         ("/api/trajectories/check", "post")):
        assert "400" in paths[path][method]["responses"], (method, path)
    delete = paths["/api/goals/{goal_id}"]["delete"]
    assert "Cancel-and-keep" in delete["description"] and "canceled" in delete["description"]


def test_a_cancelled_goal_is_kept(client: TestClient) -> None:
    gid = client.post("/api/goals", json={"position": near_goal()}).json()["id"]
    assert client.delete(f"/api/goals/{gid}").json()["status"] == "canceled"
    r = client.get(f"/api/goals/{gid}")
    assert r.status_code == 200 and r.json()["status"] == "canceled"
    assert client.delete(f"/api/goals/{gid}").status_code == 409


def test_goal_during_estop_is_409(client: TestClient) -> None:
    client.post("/api/estop")
    r = client.post("/api/goals", json={"position": near_goal()})
    assert r.status_code == 409 and "release" in r.json()["detail"]
    assert client.get("/api/goals").json() == []
