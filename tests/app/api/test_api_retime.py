"""``POST /api/trajectories/retime``: the retimed trajectory passes the service's own check."""

from __future__ import annotations

import json

from fastapi.testclient import TestClient

from sloshless.controller.kinematics import shipped_urdf_path

EXAMPLES = shipped_urdf_path().parent / "examples"


def test_retime_returns_a_trajectory_that_passes_the_check(client: TestClient) -> None:
    dash = json.loads((EXAMPLES / "violent_dash.json").read_text())
    r = client.post("/api/trajectories/retime", json=dash)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["passes"] is True and out["original"]["spills"] is True
    assert out["verdict"]["spills"] is False
    assert out["duration_s"] == out["joint_trajectory"]["points"][-1]["time_from_start"]
    again = client.post("/api/trajectories/check",
                        json={**out["joint_trajectory"], "cup": dash["cup"]}).json()
    assert again["spills"] is False and all(o["ok"] for o in again["objects"])


def test_retime_refuses_a_path_outside_the_joint_limits(client: TestClient) -> None:
    data = json.loads((EXAMPLES / "gentle_carry.json").read_text())
    data["points"][4]["positions"][data["joint_names"].index("j2n6s300_joint_2")] = 0.3
    r = client.post("/api/trajectories/retime", json=data)
    assert r.status_code in (400, 422), r.text
    assert "j2n6s300_joint_2" in r.text


def test_playback_needs_the_3d_view_and_a_valid_body(client: TestClient) -> None:
    """Without the viewer (this client's settings) nothing can be played: 409 naming why; a
    bad speed is refused before that (422 naming the field)."""
    dash = json.loads((EXAMPLES / "violent_dash.json").read_text())
    r = client.post("/api/trajectories/playback", json=dash)
    assert r.status_code == 409 and "3D view is off" in r.text, r.text
    for method in ("GET", "DELETE"):
        assert client.request(method, "/api/trajectories/playback").status_code == 409
    r = client.post("/api/trajectories/playback", json={**dash, "speed": 0.0})
    assert r.status_code == 422 and "speed" in r.text, r.text
