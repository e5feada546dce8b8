"""Token, loopback-only default, CORS off by default."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from sloshless.app.settings import Settings, load_settings
from tests.app.conftest import make_client
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal

TOKEN = "s3cret-token-123"


@pytest.fixture
def secured(settings: Settings):
    s = settings.model_copy(update={"token": Settings(token=TOKEN).token})
    with make_client(s, FakeBridge()) as c:
        yield c


COMMANDS = [("post", "/api/goals", {"position": near_goal()}), ("post", "/api/estop", None),
            ("post", "/api/estop/release", None), ("post", "/api/reset", None),
            ("put", "/api/cup", {"fill_height": 0.05}), ("get", "/api/state", None),
            ("get", "/api/payload", None), ("get", "/api/cup", None),
            ("put", "/api/payload", {"objects": []}), ("get", "/api/goals/g1", None),
            ("get", "/api/goals", None), ("delete", "/api/goals/g1", None),
            ("post", "/api/trajectories/check", {"joint_names": [], "points": []})]


@pytest.mark.parametrize("method, path, body", COMMANDS, ids=[f"{m} {p}" for m, p, _ in COMMANDS])
def test_commands_need_the_token(secured: TestClient, method: str, path: str, body) -> None:
    kwargs = {"json": body} if body is not None else {}
    r = secured.request(method.upper(), path, **kwargs)
    assert r.status_code == 401, r.text
    assert r.headers["www-authenticate"] == "Bearer"
    r = secured.request(method.upper(), path, headers={"Authorization": "Bearer wrong-token-x"},
                        **kwargs)
    assert r.status_code == 401 and "wrong token" in r.json()["detail"]
    r = secured.request(method.upper(), path, headers={"Authorization": f"Bearer {TOKEN}"},
                        **kwargs)
    assert r.status_code != 401


def test_rejected_unauthorized_goal_changes_nothing(secured: TestClient) -> None:
    secured.post("/api/goals", json={"position": near_goal()})
    goals = secured.get("/api/goals", headers={"Authorization": f"Bearer {TOKEN}"}).json()
    assert goals == []


def test_health_and_page_stay_open(secured: TestClient) -> None:
    h = secured.get("/api/health")
    assert h.status_code == 200 and h.json()["auth"] is True
    assert secured.get("/").status_code == 200


def test_websocket_needs_the_token(secured: TestClient) -> None:
    with pytest.raises(WebSocketDisconnect) as info:
        with secured.websocket_connect("/ws/telemetry") as ws:
            ws.receive_text()
    assert info.value.code == 1008
    with secured.websocket_connect(f"/ws/telemetry?token={TOKEN}") as ws:
        assert '"type":"telemetry"' in ws.receive_text()
    with secured.websocket_connect("/ws/telemetry", subprotocols=["bearer", TOKEN]) as ws:
        assert ws.accepted_subprotocol == "bearer"
        assert '"type":"telemetry"' in ws.receive_text()


def test_non_loopback_without_token_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SLOSHLESS_TOKEN", raising=False)
    with pytest.raises(ValueError, match="refusing to listen on '0.0.0.0' without a token"):
        load_settings(host="0.0.0.0")
    assert load_settings(host="0.0.0.0", token=TOKEN).host == "0.0.0.0"
    assert load_settings(host="::1").host == "::1"


def test_default_binds_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SLOSHLESS_HOST", raising=False)
    assert Settings().host == "127.0.0.1"


def test_cors_is_off_by_default_and_on_when_configured(settings: Settings) -> None:
    headers = {"Origin": "http://evil.example", "Access-Control-Request-Method": "POST"}
    with make_client(settings, FakeBridge()) as c:
        r = c.options("/api/goals", headers=headers)
        assert "access-control-allow-origin" not in r.headers
    allowed = settings.model_copy(update={"cors_origins": ["http://ops.example"]})
    with make_client(allowed, FakeBridge()) as c:
        r = c.options("/api/goals", headers={**headers, "Origin": "http://ops.example"})
        assert r.headers["access-control-allow-origin"] == "http://ops.example"
        r = c.get("/api/health", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in r.headers


def test_openapi_declares_bearer_only_when_a_token_is_set(secured: TestClient,
                                                          client: TestClient) -> None:
    """With a token: the HTTPBearer scheme on every route but health, no Authorization header
    parameter anywhere. Without: no security at all (generated clients must not demand it)."""
    with_token = secured.get("/openapi.json").json()
    assert with_token["components"]["securitySchemes"] == {
        "HTTPBearer": {"type": "http", "scheme": "bearer",
                       "description": "the service's token (SLOSHLESS_TOKEN)"}}
    for path, ops in with_token["paths"].items():
        for method, op in ops.items():
            params = [p["name"].lower() for p in op.get("parameters", [])]
            assert "authorization" not in params, (method, path)
            expected = [] if path == "/api/health" else [{"HTTPBearer": []}]
            assert op.get("security", []) == expected, (method, path)
    without = client.get("/openapi.json").json()
    assert "securitySchemes" not in without.get("components", {})
    assert not [p for p, ops in without["paths"].items() for op in ops.values()
                if "security" in op]
