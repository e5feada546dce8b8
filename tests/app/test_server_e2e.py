"""The real thing: ``sloshless serve`` on free ports with the pybullet twin and the baseline
controller; a goal followed over the WebSocket until reached; the operator page in Debian's
chromium (Playwright); a click on the floor of the 3D view; SIGTERM shutdown, robot first."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import httpx
import pytest
from websockets.sync.client import connect as ws_connect

from sloshless.controller.kinematics import shipped_urdf_path
from tests.app.helpers import (
    expand_viser_panel,
    free_port,
    near_goal,
    spawn_service,
    stop_service,
    wait_for,
)

pytestmark = pytest.mark.slow

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
OUT = Path(__file__).resolve().parents[2] / "out"

#: The 3D view (the viser page, at ``location.port`` PORT, on its own or in the operator page's
#: frame) draws at most once a second in these tests: its ``requestAnimationFrame`` callbacks
#: are held to one frame a second (every callback of that frame runs). The view is drawn in
#: software (no GPU here) at 60-130 ms of CPU a frame, and it redraws at every update the
#: service streams (30 Hz): that kept the GPU process busy on one of the 2 cores, which held back
#: every frame of the page, and with it every Playwright action and screenshot (seconds each).
#: Nothing here asserts a frame rate; the view still draws the scene it is sent, live, and the
#: screenshots are taken after waits of more than a second. Playwright's own checks run in their
#: own JS world, with the browser's requestAnimationFrame. The floor-click tests (here and in
#: test_viewer_obstacles.py) keep the view's own rate: at 1 fps the 3D obstacle test failed in
#: two of three full runs (a floor click placed nothing in 3 x 8 s; the panel's selection
#: lagged over 10 s).
VIEW_AT_1_FPS_JS = """(() => {
  if (location.port !== "PORT") return;
  const raf = window.requestAnimationFrame.bind(window);
  const caf = window.cancelAnimationFrame.bind(window);
  const pending = new Map();
  let next = 1, drawn = -Infinity;
  window.requestAnimationFrame = (cb) => {
    const id = next++;
    const tick = (t) => {
      if (t !== drawn && t - drawn < 1000) { pending.set(id, raf(tick)); return; }
      drawn = t;
      pending.delete(id);
      cb(t);
    };
    pending.set(id, raf(tick));
    return id;
  };
  window.cancelAnimationFrame = (id) => { caf(pending.get(id)); pending.delete(id); };
})();"""


def view_page(browser, viser_port: int, **kwargs):
    """``browser.new_page(**kwargs)`` with the 3D view on ``viser_port`` at one frame a second
    (:data:`VIEW_AT_1_FPS_JS`)."""
    page = browser.new_page(**kwargs)
    page.add_init_script(VIEW_AT_1_FPS_JS.replace("PORT", str(viser_port)))
    return page


class Service:
    def __init__(self) -> None:
        self.port, self.viser_port = free_port(), free_port()
        env = {k: v for k, v in os.environ.items()
               if not k.startswith("SLOSHLESS_") or k == "SLOSHLESS_DATA_DIR"}
        self.proc, self.tag = spawn_service(
            ["serve", "--port", str(self.port), "--viser-port", str(self.viser_port),
             "--controller", "baseline"], env)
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
        return stop_service(self.proc, self.tag)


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


def test_the_water_policy_carries_the_cup_through_the_service(service: Service) -> None:
    """``rl-water``, picked by name like on the page: the goal is reached, the water stays in."""
    _reset(service)
    names = {c["name"]: c for c in service.http.get("/api/health").json()["controllers"]}
    assert names["rl-water"]["available"], names["rl-water"]
    r = service.http.post("/api/goals", json={"position": near_goal(0.12, -0.03),
                                               "controller": "rl-water"})
    assert r.status_code == 201, r.text
    goal_id = r.json()["id"]
    spilled, fell = False, False
    with ws_connect(f"ws://127.0.0.1:{service.port}/ws/telemetry", open_timeout=10) as ws:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            frame = json.loads(ws.recv(timeout=5))
            spilled = spilled or frame["water"]["spilled"]
            fell = fell or bool(frame["cup"] and frame["cup"]["fell"])
            if frame["goal"] and frame["goal"]["id"] == goal_id and \
                    frame["goal"]["status"] not in ("pending", "active"):
                break
    goal = service.http.get(f"/api/goals/{goal_id}").json()
    assert goal["status"] == "reached", goal
    assert goal["controller"] == "rl-water" and goal["distance_m"] < 0.01
    assert not spilled and not fell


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
    """One screenshot (seconds each with the view's software WebGL), in ``tmp_path`` and
    ``out/``."""
    png = page.screenshot(path=str(tmp_path / name))
    OUT.mkdir(exist_ok=True)
    (OUT / name).write_bytes(png)


def test_operator_page_sets_a_goal_and_sees_it_reached(service: Service, browser,
                                                      tmp_path: Path) -> None:
    _reset(service)
    page = view_page(browser, service.viser_port, viewport={"width": 1280, "height": 760})
    page.set_default_timeout(120_000)  # the renderer is shared with the 3D view's software WebGL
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
    # A goal accepted and then failed shows why under its row: the arm-only water policy given
    # a goal 2 m away says it is out of its reach.
    r = service.http.post("/api/goals", json={"position": [2.0, 0.0, 0.8],
                                               "controller": "rl-water"})
    assert r.status_code == 201, r.text
    failed = r.json()["id"]
    why = page.locator(f"#goals tr[data-why='{failed}']")
    why.wait_for(timeout=60_000)
    goal = service.http.get(f"/api/goals/{failed}").json()
    assert goal["status"] == "failed" and goal["message"]
    assert why.inner_text().strip() == goal["message"].strip()
    page.close()


def test_clicking_the_floor_in_the_3d_view_posts_a_goal(service: Service, browser,
                                                        tmp_path: Path) -> None:
    _reset(service)
    before = len(service.http.get("/api/goals").json())
    # the view at its own frame rate: a floor click is picked against the drawn scene
    page = browser.new_page(viewport={"width": 960, "height": 640})
    page.set_default_timeout(120_000)  # software WebGL on a loaded 2-core VM is slow to draw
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


def _boxes(page, *selectors: str) -> list[dict]:
    """Layout boxes of ``selectors`` in one round trip (the renderer is shared with the 3D view's
    software WebGL, and busy)."""
    return page.evaluate("""(sels) => sels.map((s) => {
        const r = document.querySelector(s).getBoundingClientRect();
        return {x: r.x, y: r.y, width: r.width, height: r.height,
                shown: getComputedStyle(document.querySelector(s)).display !== "none"};
    })""", list(selectors))


def test_one_operator_page_at_1280x760_and_on_a_phone(service: Service, browser,
                                                     tmp_path: Path) -> None:
    """One set of controls (the page's; the 3D view's panel holds only what the view alone can
    do), the 3D view gets the room, the controls collapse, health and recordings show; at
    1280 x 760 and 390 px wide. The screenshots are in out/."""
    _reset(service)
    page = view_page(browser, service.viser_port, viewport={"width": 1280, "height": 760})
    page.set_default_timeout(120_000)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(service.url + "/")
    page.wait_for_selector("#conn.ok")
    page.wait_for_selector("#recordings td[data-state='recording']")
    page.wait_for_function("document.querySelector('#h-loop').textContent.includes('Hz')")
    assert page.locator("#h-status").inner_text() in ("ok", "degraded")  # degraded: loop late
    assert page.locator("#h-bridge").inner_text().startswith("sim: ok")
    # the form offers a first goal ahead of the tray where it stands (0.45 m, 2 cm lower)
    page.wait_for_function("document.querySelector('#gx').value === '1.00'")
    assert page.locator("#gz").input_value() == "0.78"
    assert page.locator("#rec-summary").inner_text().startswith("1 ·")
    view, panel = _boxes(page, "#view", "#panel")
    assert view["width"] >= 0.72 * 1280 and view["height"] >= 700  # the room is the view's
    assert panel["x"] >= view["x"] + view["width"] - 1  # beside it, never over it
    frame = page.frame_locator("#viewer")
    expand_viser_panel(frame, "Send gizmo goal")  # the 3D view's panel starts minimised
    for duplicate in ("E-STOP", "Release e-stop", "Reset twin", "Queue after current"):
        assert frame.get_by_text(duplicate).count() == 0, duplicate  # the page has them
    assert page.get_by_role("button", name="E-STOP").count() == 1
    page.wait_for_timeout(1500)  # let the 3D view draw for the screenshot
    _shot(page, tmp_path, "operator_1280x760.png")
    page.click("#panel-toggle")
    view, panel = _boxes(page, "#view", "#panel")
    assert not panel["shown"] and view["width"] == 1280
    _shot(page, tmp_path, "operator_1280x760_collapsed.png")
    page.click("#panel-toggle")
    assert _boxes(page, "#panel")[0]["shown"]
    page.close()

    phone = view_page(browser, service.viser_port, viewport={"width": 390, "height": 844},
                      device_scale_factor=2, is_mobile=True, has_touch=True)
    phone.set_default_timeout(120_000)
    phone.on("pageerror", lambda e: errors.append(str(e)))
    phone.goto(service.url + "/")
    phone.wait_for_selector("#conn.ok")
    phone.wait_for_selector("#recordings td[data-state='recording']")
    assert phone.evaluate("document.documentElement.scrollWidth") <= 390  # no sideways scroll
    sels = ("#view", "#estop", "#gx", "#gsend", "#goals", "#h-bridge", "#recordings")
    view, estop, *rest = _boxes(phone, *sels)
    assert view["width"] == 390 and view["height"] >= 260
    assert estop["y"] >= view["y"] + view["height"] - 1 and estop["width"] >= 340
    for sel, box in zip(sels, [view, estop, *rest], strict=True):
        assert box["x"] >= 0 and box["x"] + box["width"] <= 390 + 0.5, sel
    phone.wait_for_timeout(1500)
    _shot(phone, tmp_path, "operator_phone_390.png")
    phone.screenshot(path=str(OUT / "operator_phone_390_full.png"), full_page=True)
    phone.close()
    assert not errors, errors


def test_operator_page_checks_retimes_and_runs_a_trajectory(service: Service, browser,
                                                           tmp_path: Path) -> None:
    """The page's trajectory card: a MoveIt file loaded (violent_dash: it spills as timed),
    checked, retimed (it passes), both played in the 3D view, and the retimed one run on the
    twin as a goal, reached."""
    _reset(service)
    page = view_page(browser, service.viser_port, viewport={"width": 1280, "height": 760})
    page.set_default_timeout(120_000)
    page.goto(service.url + "/")
    page.wait_for_selector("#conn.ok", timeout=30_000)
    dash = shipped_urdf_path().parent / "examples" / "violent_dash.json"
    page.set_input_files("#traj-file", str(dash))
    page.wait_for_selector("#traj-loaded:has-text('4 points')", timeout=60_000)
    page.click("#traj-check")
    page.wait_for_selector("#traj-verdict.s-failed:has-text('spills')", timeout=60_000)
    assert "spill" in page.locator("#traj-verdict").inner_text()
    page.click("#traj-retime")
    page.wait_for_selector("#traj-retimed.s-reached:has-text('passes')", timeout=120_000)
    # both played in the 3D view: a ghost of the robot, the water as the check sees it
    page.click("#traj-play")
    page.wait_for_selector("#traj-playing.s-failed:has-text('violent_dash.json')")
    page.select_option("#traj-speed", "0.25")
    page.click("#traj-play-retimed")
    page.wait_for_selector("#traj-playing.s-reached:has-text('retimed')")
    shown = service.http.get("/api/trajectories/playback").json()
    assert shown["playing"] and shown["label"] == "retimed" and shown["speed"] == 0.25, shown
    assert shown["verdict"]["spills"] is False and shown["frames"] > 30
    assert 0.0 <= shown["t_s"] <= shown["played_s"] == pytest.approx(
        shown["verdict"]["checked_s"], abs=1e-6)
    page.wait_for_timeout(2500)  # the ghost under way, in the screenshot
    _shot(page, tmp_path, "page-trajectory-playback.png")
    bad = service.http.post("/api/trajectories/playback",
                            json={**json.loads(dash.read_text()), "speed": -1})
    assert bad.status_code == 422 and "speed" in bad.text
    assert service.http.get("/api/trajectories/playback").json()["label"] == "retimed"
    page.click("#traj-stop")
    wait_for(lambda: not service.http.get("/api/trajectories/playback").json()["playing"])
    known = {g["id"] for g in service.http.get("/api/goals").json()}
    page.click("#traj-run")
    page.wait_for_selector("#traj-loaded:has-text('running as goal')", timeout=30_000)
    new = wait_for(lambda: [g for g in service.http.get("/api/goals").json()
                            if g["id"] not in known], timeout=10)
    assert len(new) == 1 and new[0]["controller"].startswith("trajectory"), new
    page.wait_for_selector(f"#goals tr[data-goal='{new[0]['id']}'] td[data-status='reached']",
                           timeout=90_000)
    done = service.http.get(f"/api/goals/{new[0]['id']}").json()
    assert "followed the" in done["message"], done
    assert not page.locator("#traj-error").inner_text()
    _shot(page, tmp_path, "page-trajectory.png")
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
