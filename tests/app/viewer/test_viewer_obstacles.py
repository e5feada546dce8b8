"""The 3D view's obstacle tools on a real ``sloshless serve`` (the pybullet twin, the NMPC) in
Debian's chromium: a floor click places an obstacle (seen in ``/api/obstacles``), the panel
throws upright's ball at the tray while the NMPC carries the cup (the ball flies, the robot keeps
clear of it), and the panel removes the obstacle. Screenshots in ``out/``."""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest
from websockets.sync.client import connect as ws_connect

from tests.app.helpers import HOME_TRAY, expand_viser_panel, free_port, serve_process, wait_for
from tests.app.test_server_e2e import OUT, browser  # noqa: F401 - the browser fixture

pytestmark = pytest.mark.slow


def _obstacles(http) -> dict[str, dict]:
    return {o["name"]: o for o in http.get("/api/obstacles").json()["obstacles"]}


def _shot(page, name: str) -> None:
    """A screenshot in ``out/`` (one: each takes seconds with software WebGL)."""
    OUT.mkdir(exist_ok=True)
    page.screenshot(path=str(OUT / name))


def _pick(page, label: str, option: str) -> None:
    """Choose ``option`` in the panel's dropdown ``label`` (a Mantine select). Clicks are forced:
    Playwright's wait for an element to hold still over animation frames takes seconds per click
    with the view's software WebGL on a busy machine (and CSS locators: ARIA role queries over
    the whole page are slow there too)."""
    page.get_by_label(label, exact=True).click(force=True)
    page.locator("[role=option]", has_text=option).click(force=True)


def _throw(page, ws_url: str, shot: str | None = None) -> list[tuple[dict, dict]]:
    """Click "Throw ball at tray"; the telemetry frames (and the ball in each) until it lands,
    read on a thread of their own (a screenshot takes seconds with software WebGL, and the
    telemetry keeps only a client's latest frame meanwhile)."""
    frames: list[tuple[dict, dict]] = []
    flying, done = threading.Event(), threading.Event()
    failure: list[BaseException] = []

    def read(ws) -> None:
        try:
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                f = json.loads(ws.recv(timeout=5))
                ball = next((o for o in f["obstacles"] if o["name"] == "ball"), None)
                if ball is None or (frames == [] and ball["velocity"] == [0.0, 0.0, 0.0]):
                    continue  # not thrown yet (or the last throw's ball, landed)
                frames.append((f, ball))
                flying.set()
                if ball["velocity"] == [0.0, 0.0, 0.0]:
                    break  # landed
        except BaseException as exc:  # re-raised on the test's thread
            failure.append(exc)
        finally:
            flying.set()
            done.set()

    with ws_connect(ws_url, open_timeout=10) as ws:
        reader = threading.Thread(target=read, args=(ws,), daemon=True)
        reader.start()
        # a click dispatched in the page at once: Playwright's own click first waits for the
        # element over animation frames, one or two seconds with a busy machine's software
        # WebGL, as long as the NMPC's turn the ball is thrown during
        page.evaluate("""[...document.querySelectorAll("button")]
            .find((b) => b.textContent.includes("Throw ball at tray")).click()""")
        page.mouse.move(5, 400)  # no tooltip over the view
        if shot is not None and flying.wait(30) and frames:  # the browser draws it later
            _shot(page, shot)
        done.wait(40)
        reader.join(5)
    if failure:
        raise failure[0]
    assert frames, "the thrown ball never appeared in the telemetry"
    return frames


def _goal_status(http, goal_id: str) -> str:
    return http.get(f"/api/goals/{goal_id}").json()["status"]


def test_place_throw_and_remove_obstacles_from_the_3d_view(browser) -> None:  # noqa: F811
    viser_port = free_port()
    with serve_process(viser_port=viser_port) as http:
        ws_url = str(http.base_url).replace("http://", "ws://").rstrip("/") + "/ws/telemetry"
        page = browser.new_page(viewport={"width": 960, "height": 640})
        page.set_default_timeout(120_000)  # software WebGL on a loaded 2-core VM is slow
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(f"http://127.0.0.1:{viser_port}/")
        canvas = page.locator("canvas").first
        canvas.wait_for(timeout=30_000)
        expand_viser_panel(page, "Floor click")  # it starts minimised
        _pick(page, "Floor click", "places an obstacle")
        page.get_by_text("Obstacles", exact=True).click(force=True)  # unfold the folder

        # A click on the floor places a cylinder there (the panel's default shape and size).
        box = canvas.bounding_box()
        placed = {}
        for fx, fy in ((0.15, 0.62), (0.1, 0.72), (0.2, 0.52)):  # behind the robot, left
            page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
            try:
                placed = wait_for(lambda: _obstacles(http), timeout=8)
                break
            except AssertionError:
                continue
        assert list(placed) == ["cylinder-1"], placed
        cyl = placed["cylinder-1"]
        assert cyl["shape"] == "cylinder" and cyl["radius"] == 0.15 and cyl["height"] == 1.0
        assert cyl["position"][2] == 0.0 and cyl["velocity"] is None
        assert wait_for(lambda: page.get_by_label("Obstacle", exact=True).input_value()
                        == "cylinder-1", timeout=10)
        page.wait_for_timeout(1000)  # let the view draw it for the screenshot
        _shot(page, "page-obstacles.png")

        # Thrown at the idle robot (no goal, so no controller dodges), the ball hits the tray:
        # the throw is aimed true, and the telemetry says so.
        idle = _throw(page, ws_url)
        assert min(b["clearance_m"] for _, b in idle) <= 0.0, "the throw missed a still tray"
        assert http.post("/api/reset").status_code == 200

        # The NMPC turns the tray a quarter turn where it is (a second or two): the ball thrown
        # meanwhile, at where the tray is, flies past it. A throw that finds the goal already
        # reached (and the still tray hit) is thrown again, from a reset, on a new turn.
        for _ in range(5):
            r = http.post("/api/goals", json={"position": list(HOME_TRAY), "yaw": math.pi / 2,
                                              "controller": "nmpc"})
            assert r.status_code == 201, r.text
            goal_id = r.json()["id"]
            # active once its NMPC is built (compiled first on a cold cache), its path planned
            wait_for(lambda g=goal_id: _goal_status(http, g) == "active", timeout=400,
                     period=0.1)
            frames = _throw(page, ws_url, shot="page-obstacles-throw.png")
            first = next(f["goal"] for f, b in frames if b["velocity"] != [0.0, 0.0, 0.0])
            if first is not None and first["id"] == goal_id and first["status"] == "active":
                break
            assert wait_for(lambda g=goal_id: _goal_status(http, g) == "reached", timeout=60)
            assert http.post("/api/reset").status_code == 200
        else:
            pytest.fail("each of five turns was over before the page's throw left")
        ball_ob = _obstacles(http)["ball"]
        assert ball_ob["ballistic"] and ball_ob["radius"] == 0.11
        vx, vy, vz = ball_ob["velocity"]
        # thrown from the robot's right: across it, leftwards. Aimed from the state the service
        # had at the click; the first frame of the flight may come a few periods later on a
        # loaded machine, with the base turned further (0.23 rad once): 0.35 rad
        yaw = frames[0][0]["base"]["yaw"]
        across = math.atan2(vy, vx) - (yaw + math.pi / 2)
        assert abs(math.atan2(math.sin(across), math.cos(across))) < 0.35
        assert (math.hypot(vx, vy), vz) == pytest.approx((2.67, 3.68), abs=1e-6)  # upright's
        flight = [b for _, b in frames if b["velocity"] != [0.0, 0.0, 0.0]]
        assert len(flight) >= 10, "the ball did not fly"
        d = np.array([vx, vy]) / math.hypot(vx, vy)
        along = [float(np.dot(b["position"][:2], d)) for b in flight]
        zs = [b["position"][2] for b in flight]
        assert along == sorted(along) and along[-1] - along[0] > 1.0  # flies across, at the tray
        assert max(zs) > zs[0] + 0.3 and zs[-1] < max(zs)  # up, then down
        tray0 = np.array(frames[0][0]["tray"]["position"][:2])
        assert along[0] == pytest.approx(float(np.dot(tray0, d)) - 2.0, abs=0.15)  # 2 m away
        # the NMPC was driving when the ball was thrown, and its goal did not fail in the
        # flight (it may be reached before the ball lands: the turn takes a second or two and
        # the page's click as long on a busy machine's software WebGL)
        during = [f["goal"] for f, b in frames if b in flight]
        assert during[0]["id"] == goal_id and during[0]["status"] == "active", during[0]
        assert all(g is None or (g["id"] == goal_id and g["status"] in ("active", "reached"))
                   for g in during), during
        assert wait_for(lambda: _goal_status(http, goal_id) == "reached", timeout=60)
        # while the NMPC drove, the ball never touched the robot (a robot that has reached its
        # goal holds still and no controller dodges, as for the idle throw above)
        driving = [b for f, b in frames if f["goal"] is not None and f["goal"]["id"] == goal_id
                   and f["goal"]["status"] == "active"]
        assert driving, "the goal was not active while the ball flew"
        clearance = min(b["clearance_m"] for b in driving)
        assert clearance > 0.0, f"the ball hit the robot (clearance {clearance:.3f} m)"
        print(f"ball: closest {clearance:.3f} m to the moving robot, "
              f"{min(b['clearance_m'] for _, b in idle):.3f} m to the idle one")

        # The panel removes the cylinder (the one picked in "Obstacle").
        _pick(page, "Obstacle", "cylinder-1")
        page.locator("button", has_text="Remove obstacle").click(force=True)
        assert wait_for(lambda: "cylinder-1" not in _obstacles(http), timeout=10)
        page.close()
        assert not errors, errors
