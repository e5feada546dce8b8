"""``GET`` / ``PUT /api/payload``, the one-cup ``/api/cup`` on top of it, and the per-object
telemetry, on a real server: uvicorn on a free port in a thread with the fake robot (joints only,
as a real robot: objects placed from the kinematics, water estimated per container), talked to
over HTTP and the WebSocket; the operator page in Debian's chromium (Playwright)."""

from __future__ import annotations

import copy
import json
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest
import uvicorn
from websockets.sync.client import connect as ws_connect

from sloshless.app.main import create_app
from sloshless.app.schemas import WAITER_PAYLOAD
from sloshless.app.settings import Settings
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for
from tests.app.test_server_e2e import OUT, browser  # noqa: F401 - the chromium fixture

TWO_CUPS = [
    {"name": "left", "shape": "cylinder", "radius": 0.035, "height": 0.10, "mass": 0.05,
     "friction": 0.5, "position": [0.0, 0.06], "fill_height": 0.07},
    {"name": "right", "shape": "cylinder", "radius": 0.035, "height": 0.10, "mass": 0.05,
     "friction": 0.5, "position": [0.0, -0.06], "fill_height": 0.07},
]


@dataclass
class Served:
    url: str
    ws: str
    http: httpx.Client
    bridge: FakeBridge


@pytest.fixture
def served():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    bridge = FakeBridge()
    settings = Settings(viewer=False, controller="fake", controller_builds="thread")
    app = create_app(settings, bridge_factory=lambda s, r, st: bridge, warm_controller=False)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, timeout=30.0)
    url = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=url, timeout=10.0) as http:
        yield Served(url, f"ws://127.0.0.1:{port}/ws/telemetry", http, bridge)
    server.should_exit = True
    thread.join(10.0)


def _put(svc: Served, body) -> httpx.Response:
    return svc.http.put("/api/payload", json=body)


def test_put_then_get_payload_round_trips_and_reaches_the_bridge(served: Served) -> None:
    r = _put(served, {"objects": WAITER_PAYLOAD})
    assert r.status_code == 200, r.text
    body = r.json()
    assert "bridge" in body["applied_to"] and "controllers" in body["applied_to"]
    got = served.http.get("/api/payload").json()
    assert [o["name"] for o in got["objects"]] == ["left", "bottle", "saucer", "espresso"]
    for sent, back in zip(WAITER_PAYLOAD, got["objects"], strict=True):
        for key, value in sent.items():
            if isinstance(value, str):
                assert back[key] == value, key
            else:
                assert back[key] == pytest.approx(value), key
    espresso = next(p for p in got["placements"] if p["name"] == "espresso")
    assert espresso["support"] == "saucer"
    assert espresso["base_tray"] == pytest.approx([0.065, 0.0, 0.012])  # on the saucer's top
    assert got["total_mass_kg"] == pytest.approx(body["total_mass_kg"])
    assert served.bridge.payloads[-1].names == ["left", "bottle", "saucer", "espresso"]
    # /api/cup is the first object
    cup = served.http.get("/api/cup").json()["cup"]
    assert (cup["radius"], cup["fill_height"]) == (0.035, 0.07)
    # a plain list is a payload too
    r = _put(served, TWO_CUPS)
    assert r.status_code == 200, r.text
    assert [o["name"] for o in served.http.get("/api/payload").json()["objects"]] == \
        ["left", "right"]


def _bad(change) -> list[dict]:
    objs = copy.deepcopy(WAITER_PAYLOAD)
    change(objs)
    return objs


BAD = [
    ("overlap", _bad(lambda o: o[1].update(position=[-0.09, 0.0])), "objects.1.position",
     "'bottle'", "overlaps"),
    ("missing support", _bad(lambda o: o[3].update(on="plate")), "objects.3.on", "'espresso'",
     "no object named 'plate'"),
    ("water above the rim", _bad(lambda o: o[0].update(fill_height=0.12)),
     "objects.0.fill_height", "'left'", "above the rim"),
    ("off the tray", _bad(lambda o: o[2].update(position=[0.2, 0.0])), "objects.2.position",
     "'saucer'", "off the tray"),
    ("cycle", _bad(lambda o: o[2].update(on="espresso")), "objects.2.on", "'saucer'", "cycle"),
    ("a string number", _bad(lambda o: o[1].update(mass="0.8")), "objects.1.mass", "'bottle'",
     "JSON number"),
    ("negative mass", _bad(lambda o: o[1].update(mass=-1.0)), "objects.1.mass", "'bottle'",
     "greater than 0"),
    ("unknown field", _bad(lambda o: o[0].update(lid=True)), "objects.0.lid", "'left'",
     "not permitted"),
]


@pytest.mark.parametrize("objects, field, name, why", [b[1:] for b in BAD],
                         ids=[b[0] for b in BAD])
def test_bad_payload_is_422_naming_object_and_field_and_changes_nothing(
        served: Served, objects: list, field: str, name: str, why: str) -> None:
    assert _put(served, TWO_CUPS).status_code == 200
    before = served.http.get("/api/payload").json()
    sets = len(served.bridge.payloads)
    r = _put(served, {"objects": objects})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "\n" not in detail and detail.startswith(field + ": "), detail
    assert name in detail and why in detail, detail
    assert field in [e["field"] for e in r.json()["errors"]]
    assert served.http.get("/api/payload").json() == before
    assert len(served.bridge.payloads) == sets


def test_payload_is_409_during_a_goal(served: Served) -> None:
    before = served.http.get("/api/payload").json()
    g = served.http.post("/api/goals", json={"position": near_goal(0.4)})
    assert g.status_code == 201, g.text
    r = _put(served, {"objects": WAITER_PAYLOAD})
    assert r.status_code == 409, r.text
    assert "goal" in r.json()["detail"]
    r = served.http.put("/api/cup", json={"radius": 0.04, "height": 0.12, "fill_height": 0.06})
    assert r.status_code == 409
    assert served.http.get("/api/payload").json() == before
    served.http.delete(f"/api/goals/{g.json()['id']}")


def test_a_cup_too_wide_for_the_tray_is_422_on_radius(served: Served) -> None:
    before = served.http.get("/api/payload").json()
    for radius in (0.15, 0.2):
        r = served.http.put("/api/cup", json={"radius": radius, "height": 0.12,
                                              "fill_height": 0.06})
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["field"] == "radius"
        assert "does not fit on the tray" in r.json()["detail"]
    assert served.http.get("/api/payload").json() == before


def _frames_with(ws_url: str, names: list[str], n: int = 5, timeout: float = 20.0) -> list:
    out = []
    with ws_connect(ws_url, open_timeout=10) as ws:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and len(out) < n:
            frame = json.loads(ws.recv(timeout=5))
            if [o["name"] for o in frame["objects"]] == names:
                out.append(frame)
    assert len(out) == n, f"no {n} frames with objects {names}"
    return out


def test_telemetry_frames_carry_every_object_of_a_two_cup_payload(served: Served) -> None:
    assert _put(served, {"objects": TWO_CUPS}).status_code == 200
    frame = _frames_with(served.ws, ["left", "right"])[-1]
    left, right = frame["objects"]
    p_tray = np.asarray(frame["tray"]["position"])
    for o in (left, right):
        assert o["shape"] == "cylinder" and o["observed"] is False  # a robot without a tracker
        assert o["slip_m"] is None and o["fell"] is None
        assert set(o["water"]) == {"slosh_deg", "spill_margin", "wall_rise_m", "normal",
                                   "rise_azimuth_deg", "spilled"}
        assert o["water"]["spill_margin"] > 0.99 and not o["water"]["spilled"]
        assert len(o["quat_wxyz"]) == 4
    # 12 cm apart on the tray, either side of its centre
    pl, pr = np.asarray(left["position"]), np.asarray(right["position"])
    assert np.linalg.norm(pl - pr) == pytest.approx(0.12, abs=1e-6)
    assert (pl + pr) / 2 == pytest.approx(p_tray, abs=1e-6)
    # the first object stays the frame's water
    assert frame["water"]["spill_margin"] == pytest.approx(left["water"]["spill_margin"])


@pytest.mark.slow
def test_operator_page_shows_one_row_per_object(served: Served, browser,  # noqa: F811
                                               tmp_path: Path) -> None:
    assert _put(served, {"objects": WAITER_PAYLOAD}).status_code == 200
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(served.url + "/")
    page.wait_for_selector("#conn.ok", timeout=30_000)
    page.wait_for_selector("#objects tr[data-object='espresso']", timeout=20_000)
    rows = page.locator("#objects tbody tr")
    assert rows.count() == 4
    assert [rows.nth(i).get_attribute("data-object") for i in range(4)] == \
        ["left", "bottle", "saucer", "espresso"]
    # liquids have a spill-margin bar, the others none
    assert page.locator("#objects tr[data-object='left'] .bar").is_visible()
    assert page.locator("#objects tr[data-object='espresso'] .bar").is_visible()
    assert page.locator("#objects tr[data-object='bottle'] .bar").is_hidden()
    assert "no water" in page.locator("#objects tr[data-object='bottle']").inner_text()
    margin = float(page.locator("#objects tr[data-object='left']").get_attribute("data-margin"))
    assert margin > 0.99
    # live: a new payload changes the rows
    assert _put(served, TWO_CUPS).status_code == 200
    page.wait_for_selector("#objects tr[data-object='right']", timeout=10_000)
    assert page.locator("#objects tbody tr").count() == 2
    assert _put(served, {"objects": WAITER_PAYLOAD}).status_code == 200
    page.wait_for_selector("#objects tr[data-object='espresso']", timeout=10_000)
    page.screenshot(path=str(tmp_path / "operator_objects.png"))
    OUT.mkdir(exist_ok=True)
    page.screenshot(path=str(OUT / "operator_objects.png"))
    assert not errors, errors
    page.close()
