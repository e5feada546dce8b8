"""``sim run --record``: the robot, its payload, the obstacles, the goal and the plan are in the
recording in Foxglove's own schemas. Every Foxglove message decodes with the schema Foxglove's SDK
registers (and holds nothing else); every link has a transform that agrees with the robot
model; every object and obstacle has an entity; the water surface is tilted as the pendulum
says; the URDF is in the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

from sloshless.app.cli import main
from sloshless.controller.kinematics import RobotModel
from sloshless.sims import foxglove_scene as fox
from tests.foxglove_schemas import decode_strict, message_class

SCENARIO = """
name: foxglove-check
description: Everything Foxglove draws, briefly.
robot:
  base: {x: 0.0, y: 0.0, yaw: 0.0}
  arm: home
payload:
  - {name: glass, shape: cylinder, radius: 0.035, height: 0.10, mass: 0.05, friction: 0.5,
     position: [-0.09, 0.06], fill_height: 0.07}
  - {name: block, shape: box, size: [0.05, 0.05, 0.04], mass: 0.1, friction: 0.5,
     position: [-0.09, -0.06]}
controller: baseline
obstacles:
  - {name: pillar, shape: cylinder, radius: 0.15, height: 2.0, position: [1.6, 0.0, 0.0]}
  - {name: crate, shape: box, size: [0.4, 0.4, 0.6], position: [0.8, -1.1, 0.0]}
  - {name: ball, shape: sphere, radius: 0.11, position: [2.4, 2.0, 0.8],
     velocity: [0.0, -1.0, 0.0]}
goals:
  - {position: [2.0, 0.0, 0.75], yaw: 0.0, timeout: 0.3}
duration: 0.5
"""


def _pose(p: dict, q: dict) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q.get(k, 0.0) for k in "xyzw"]).as_matrix()
    T[:3, 3] = [p.get(k, 0.0) for k in "xyz"]
    return T


def _in_world(edges: dict, link: str) -> np.ndarray:
    """``link``'s pose in the world, composed along the transforms' tree."""
    e = edges[link]
    T = _pose(e["translation"], e["rotation"])
    return T if e["parent_frame_id"] == "world" else _in_world(edges, e["parent_frame_id"]) @ T


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("fox")
    (tmp / "scn.yaml").write_text(SCENARIO)
    out = tmp / "run.mcap"
    assert main(["sim", "run", str(tmp / "scn.yaml"), "--no-progress", "--record",
                 str(out)]) == 0
    got: dict = {"schemas": {}, "msgs": {}}
    with open(out, "rb") as f:
        reader = make_reader(f)
        got["attachments"] = {a.name: a.data for a in reader.iter_attachments()}
        classes = {}
        for schema, ch, m in reader.iter_messages():
            if ch.message_encoding == "json":
                data = json.loads(m.data)
            else:
                got["schemas"][ch.topic] = (schema.name, schema.encoding, bytes(schema.data),
                                            ch.message_encoding)
                if ch.topic not in classes:
                    classes[ch.topic] = message_class(schema.name, schema.data)
                data = decode_strict(classes[ch.topic], m.data)
            got["msgs"].setdefault(ch.topic, []).append(data)
    return got


def test_foxglove_topics_carry_foxglove_s_own_schemas(recording: dict) -> None:
    assert set(recording["schemas"]) == set(fox.FOXGLOVE_TOPICS)
    for topic, (name, encoding, data, msg_encoding) in recording["schemas"].items():
        sdk = fox.FOXGLOVE_TOPICS[topic].get_schema()
        assert (name, encoding, data, msg_encoding) == (sdk.name, "protobuf", bytes(sdk.data),
                                                         "protobuf"), topic
    urdf = RobotModel().urdf
    assert recording["msgs"]["/robot_description"] == [{"data": urdf}]
    assert recording["attachments"] == {"robot.urdf": urdf.encode()}


def test_every_link_has_a_transform_every_tick_agreeing_with_the_model(recording: dict) -> None:
    links = fox.RobotTree(RobotModel()).links
    tel, tfs = recording["msgs"]["/telemetry"], recording["msgs"]["/tf"]
    assert len(tfs) == len(tel) > 10
    for frame, msg in zip(tel, tfs, strict=True):
        edges = {t["child_frame_id"]: t for t in msg["transforms"]}
        assert set(edges) == set(links) and len(msg["transforms"]) == len(links)
        T_tray = _in_world(edges, "tray")
        np.testing.assert_allclose(T_tray[:3, 3], frame["p_world_tray"], atol=1e-6)
        q = frame["quat_world_tray_wxyz"]
        np.testing.assert_allclose(Rotation.from_matrix(T_tray[:3, :3]).as_quat(canonical=True),
                                   Rotation.from_quat([*q[1:], q[0]]).as_quat(canonical=True),
                                   atol=1e-6)


def test_every_object_and_obstacle_is_an_entity(recording: dict) -> None:
    tel = recording["msgs"]["/telemetry"]
    payload, obstacles = recording["msgs"]["/scene/payload"], recording["msgs"]["/scene/obstacles"]
    assert len(payload) == len(obstacles) == len(tel)
    tilted = 0
    for frame, upd in zip(tel, payload, strict=True):
        ents = {e["id"]: e for e in upd["entities"]}
        assert set(ents) == {"payload/glass", "payload/block"} and not upd["deletions"]
        assert len(ents["payload/block"]["cubes"]) == 1
        glass, surface = ents["payload/glass"]["cylinders"][0], \
            ents["payload/glass"]["cylinders"][2]
        assert glass["size"] == {"x": 0.07, "y": 0.07, "z": 0.1}
        o = frame["objects"][0]
        q = o["quat_world_wxyz"]
        normal = Rotation.from_quat([*q[1:], q[0]]).apply(o["water_normal"])
        z = Rotation.from_quat([surface["pose"]["orientation"][k] for k in "xyzw"]).apply(
            [0, 0, 1])
        np.testing.assert_allclose(z, normal, atol=1e-9)  # the pendulum's surface
        tilted += np.degrees(np.arccos(min(1.0, normal[2]))) > 1.0
    assert tilted > 0  # the surface did tilt (the baseline's start sloshes it)
    ball_y = []
    for upd in obstacles:
        ents = {e["id"]: e for e in upd["entities"]}
        assert set(ents) == {"obstacle/pillar", "obstacle/crate", "obstacle/ball"}
        assert ents["obstacle/pillar"]["cylinders"][0]["size"] == {"x": 0.3, "y": 0.3, "z": 2.0}
        assert ents["obstacle/crate"]["cubes"][0]["pose"]["position"]["z"] == pytest.approx(0.3)
        ball_y.append(ents["obstacle/ball"]["spheres"][0]["pose"]["position"]["y"])
    assert ball_y[0] == pytest.approx(2.0, abs=0.02) and ball_y[-1] < ball_y[0] - 0.4  # it moves


def test_the_goal_is_drawn_while_it_runs_and_the_plan_is_poses(recording: dict) -> None:
    shown, ended = recording["msgs"]["/scene/goal"]
    assert [e["id"] for e in shown["entities"]] == ["goal/goal0"]
    assert shown["entities"][0]["spheres"][0]["pose"]["position"] == {"x": 2.0, "y": 0.0,
                                                                       "z": 0.75}
    assert ended["entities"] == [] and [d["id"] for d in ended["deletions"]] == ["goal/goal0"]
    plans = recording["msgs"]["/controller/predicted_path"]
    assert plans and all(p["frame_id"] == "world" and p["poses"] for p in plans)


def test_the_shipped_layout_is_the_sdk_s_and_names_what_recordings_hold(recording: dict) -> None:
    from sloshless.app.schemas import TelemetryFrame
    from sloshless.sims.foxglove_layout import layout_json

    shipped = Path(__file__).parents[2] / "docs" / "foxglove-layout.json"
    # python -m sloshless.sims.foxglove_layout rewrites it
    assert shipped.read_text() == layout_json()
    text = json.loads(shipped.read_text())
    scene, plots = text["content"]["items"][0]["content"], text["content"]["items"][1]["content"]
    cfg = scene["config"]
    assert set(cfg["topics"]) | {cfg["layers"]["robot"]["topic"]} <= set(recording["msgs"])
    assert cfg["fixedFrame"] == "world" and cfg["followTf"] in fox.RobotTree(RobotModel()).links
    service = TelemetryFrame.model_json_schema()
    runner = recording["msgs"]["/telemetry"][-1]

    def in_service(path: list[str], schema: dict) -> bool:
        node: dict = schema
        for part in path:
            name = part.split("[")[0]
            node = node.get("properties", {}).get(name)
            if node is None:
                return False
            ref = (node.get("$ref") or (node.get("items") or {}).get("$ref")
                   or next((a["$ref"] for a in node.get("anyOf", []) if "$ref" in a), None))
            if ref:
                node = service["$defs"][ref.rsplit("/", 1)[1]]
        return True

    for item in plots["items"]:
        for series in item["content"]["config"]["paths"]:
            topic, _, fields = series["value"].partition(".")
            path = fields.split(".")
            if topic == "/commands":
                assert path[0] in recording["msgs"]["/commands"][0], series
            elif "(service)" in series["label"]:
                assert in_service(path, service), series
            else:
                assert path[0] in runner, series
