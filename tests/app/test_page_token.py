"""The operator page on a service with a token: entering it unlocks the telemetry and the
commands, also for a token a WebSocket subprotocol cannot carry (base64: '/', '+', '=').

uvicorn in a thread with the fake robot (no pybullet); Debian's chromium through Playwright."""

from __future__ import annotations

import socket
import threading

import pytest
import uvicorn

from sloshless.app.main import create_app
from sloshless.app.settings import Settings
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for
from tests.app.test_server_e2e import browser  # noqa: F401 - the chromium fixture

pytestmark = pytest.mark.slow

TOKEN = "q7/Zk+w2Rf9=="  # base64-like: not a valid subprotocol token


@pytest.fixture
def secured_url():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bridge = FakeBridge()
    settings = Settings(viewer=False, controller="fake", controller_builds="thread", token=TOKEN)
    app = create_app(settings, bridge_factory=lambda s, r, st: bridge, warm_controller=False)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, timeout=30.0)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(10.0)


def test_a_base64_token_unlocks_telemetry_and_goals(secured_url: str, browser) -> None:  # noqa: F811
    page = browser.new_page(viewport={"width": 1100, "height": 700})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(secured_url + "/")
    page.wait_for_selector("#auth-card:not([hidden])", timeout=20_000)
    assert page.locator("#conn").inner_text() == "offline"  # no token yet: refused
    page.fill("#token", TOKEN)
    page.click("#token-save")
    page.wait_for_selector("#conn.ok", timeout=20_000)
    x, y, z = near_goal(0.1)
    page.fill("#gx", f"{x:.3f}")
    page.fill("#gy", f"{y:.3f}")
    page.fill("#gz", f"{z:.3f}")
    page.click("#gsend")
    page.wait_for_selector("#goals td[data-status='reached']", timeout=30_000)
    assert page.locator("#goal-error").inner_text() == ""
    assert not errors, errors
    page.close()
