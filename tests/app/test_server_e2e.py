"""The real thing: ``sloshless serve`` on free ports with the pybullet twin and the baseline
controller; a goal followed over the WebSocket until reached; the operator page in Debian's
chromium (Playwright); a click on the floor of the 3D view; SIGTERM shutdown, robot first."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect as ws_connect

from tests.app.helpers import near_goal, wait_for

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
OUT = Path(__file__).resolve().parents[2] / "out"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Service:
    def __init__(self) -> None:
        self.port, self.viser_port = _free_port(), _free_port()
        exe = Path(sys.executable).with_name("sloshless")
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("SLOSHLESS_") or k == "SLOSHLESS_DATA_DIR"}
        self.proc = subprocess.Popen(
            [str(exe), "serve", "--port", str(self.port), "--viser-port", str(self.viser_port),
             "--controller", "baseline"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.url = f"http://127.0.0.1:{self.port}"
        self.http = httpx.Client(base_url=self.url, timeout=10.0)

    def wait_ready(self) -> None:
        def ready() -> bool:
            if self.proc.poll() is not None:
                raise AssertionError("serve exited:\n" + self.proc.stdout.read())
            try:
                return self.http.get("/api/health").status_code == 200
            except httpx.HTTPError:
                return False

        wait_for(ready, timeout=90.0, period=0.2)

    def terminate(self) -> tuple[int, str]:
        self.http.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return self.proc.returncode, out


@pytest.fixture(scope="module")
def service():
    svc = Service()
    try:
        svc.wait_ready()
        yield svc
    finally:
        code, out = svc.terminate()
        svc.exit = (code, out)  # type: ignore[attr-defined]
        _SHUTDOWN.update(code=code, out=out)


_SHUTDOWN: dict = {}


def _reset(svc: Service) -> None:
    assert svc.http.post("/api/estop/release").status_code == 200
    assert svc.http.post("/api/reset").status_code == 200


def test_goal_followed_over_the_websocket_until_reached(service: Service) -> None:
    _reset(service)
    health = service.http.get("/api/health").json()
    assert health["bridge"]["name"] == "sim" and health["viewer"]["port"] == service.viser_port
    r = service.http.post("/api/goals", json={"position": near_goal(0.15, -0.04), "yaw": 0.0,
                                               "controller": "baseline"})
    assert r.status_code == 201, r.text
    goal_id = r.json()["id"]
    statuses = []
    with ws_connect(f"ws://127.0.0.1:{service.port}/ws/telemetry", open_timeout=10) as ws:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            frame = json.loads(ws.recv(timeout=5))
            if frame["goal"] and frame["goal"]["id"] == goal_id:
                statuses.append(frame["goal"]["status"])
                if frame["goal"]["status"] not in ("pending", "active"):
                    break
    assert statuses and statuses[-1] == "reached", statuses[-5:]
    assert "active" in statuses
    assert frame["cup"] is not None and not frame["cup"]["fell"]
    assert not frame["water"]["spilled"] and frame["water"]["spill_margin"] > 0
    goal = service.http.get(f"/api/goals/{goal_id}").json()
    assert goal["status"] == "reached" and goal["distance_m"] < 0.03


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists() or shutil.which("chromium") is None:
        pytest.skip("Debian's chromium is not installed (/usr/bin/chromium): "
                    "apt-get install chromium, or run `make test`")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


def _shot(page, tmp_path: Path, name: str) -> None:
    page.screenshot(path=str(tmp_path / name))
    OUT.mkdir(exist_ok=True)
    page.screenshot(path=str(OUT / name))


def test_operator_page_sets_a_goal_and_sees_it_reached(service: Service, browser,
                                                      tmp_path: Path) -> None:
    _reset(service)
    page = browser.new_page(viewport={"width": 1280, "height": 760})
    page.goto(service.url + "/")
    page.wait_for_selector("#conn.ok", timeout=30_000)
    assert page.locator("#viewer").get_attribute("src").endswith(f":{service.viser_port}/")
    x, y, z = near_goal(0.12, -0.03)
    page.fill("#gx", f"{x:.3f}")
    page.fill("#gy", f"{y:.3f}")
    page.fill("#gz", f"{z:.3f}")
    page.fill("#gyaw", "0")
    page.select_option("#gctrl", "baseline")
    known = {g["id"] for g in service.http.get("/api/goals").json()}
    page.click("#gsend")
    new = wait_for(lambda: [g for g in service.http.get("/api/goals").json()
                            if g["id"] not in known], timeout=10)
    assert len(new) == 1 and new[0]["position"] == pytest.approx([x, y, z], abs=1e-3)
    page.wait_for_selector(f"#goals tr[data-goal='{new[0]['id']}'] td[data-status='reached']",
                           timeout=60_000)
    assert page.locator("#t-margin").inner_text() != "–"
    assert page.locator("#banner").is_hidden()
    page.wait_for_timeout(1500)  # let the 3D view catch up for the screenshot
    _shot(page, tmp_path, "operator_page.png")
    # A rejected goal shows the service's reason next to the form.
    page.fill("#gz", "5")
    page.click("#gsend")
    page.wait_for_selector("#goal-error:has-text('above the arm')", timeout=10_000)
    page.close()


def test_clicking_the_floor_in_the_3d_view_posts_a_goal(service: Service, browser,
                                                        tmp_path: Path) -> None:
    _reset(service)
    before = len(service.http.get("/api/goals").json())
    page = browser.new_page(viewport={"width": 960, "height": 640})
    page.goto(f"http://127.0.0.1:{service.viser_port}/")
    canvas = page.locator("canvas").first
    canvas.wait_for(timeout=30_000)
    page.wait_for_timeout(3000)  # scene and panel arrive over viser's WebSocket
    _shot(page, tmp_path, "viser_view.png")
    box = canvas.bounding_box()
    goals = []
    for fx, fy in ((0.3, 0.8), (0.25, 0.9), (0.4, 0.85)):
        page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        try:
            goals = wait_for(lambda: service.http.get("/api/goals").json()[before:], timeout=5)
            break
        except AssertionError:
            continue
    assert goals, "no goal was posted by clicking the floor"
    g = goals[0]
    assert g["position"][2] == pytest.approx(0.796, abs=1e-3)  # the panel's default height
    service.http.post("/api/estop")
    page.close()


def test_sigterm_stops_the_robot_first_and_exits_cleanly(service: Service) -> None:
    """Runs last in this module; the fixture's teardown sends SIGTERM and records the output."""
    assert service.proc.poll() is None


def teardown_module(module) -> None:
    code, out = _SHUTDOWN.get("code"), _SHUTDOWN.get("out", "")
    assert code == 0, out
    lines = out.splitlines()
    robot = next(i for i, line in enumerate(lines) if "robot stopped, control loop joined" in line)
    viser = next(i for i, line in enumerate(lines) if "Server stopped" in line)
    assert robot < viser
