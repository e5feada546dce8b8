"""``sloshless serve --foxglove-port``: a real service answers a client speaking Foxglove's
WebSocket protocol on loopback: serverInfo, the channels advertised with Foxglove's schemas, and
after subscribing, binary message frames: a ``FrameTransforms`` of every link, the goal sent
meanwhile as a ``SceneUpdate`` entity, the URDF (each decoded with the advertised schema)."""

from __future__ import annotations

import asyncio
import base64
import json
import struct

import pytest
import websockets

from sloshless.app.settings import Settings
from sloshless.controller.kinematics import RobotModel
from sloshless.sims import foxglove_scene as fox
from tests.app.helpers import free_port, near_goal, serve_running
from tests.foxglove_schemas import decode_strict, message_class

SUBPROTOCOL = "foxglove.sdk.v1"  # what the SDK's server speaks (its JSON + binary opcodes)
MESSAGE_DATA = 0x01  # binary opcode: subscription id (u32), log time (u64), payload


async def _session(port: int, http) -> dict:
    """Connect, read serverInfo and the advertisements, subscribe to ``/tf``, ``/scene/goal``
    and ``/robot_description``, send a goal once a ``/tf`` message came; collect one message of
    each (the goal's with an entity)."""
    got: dict = {"by_topic": {}}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                  open_timeout=10) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        channels: dict[str, dict] = {}
        while not {fox.TF, fox.SCENE_GOAL, fox.ROBOT_DESCRIPTION} <= set(channels):
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if msg["op"] == "serverInfo":
                got["server_info"] = msg
            elif msg["op"] == "advertise":
                channels.update({c["topic"]: c for c in msg["channels"]})
        got["channels"] = channels
        wanted = {7: fox.TF, 8: fox.SCENE_GOAL, 9: fox.ROBOT_DESCRIPTION}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": channels[t]["id"]} for i, t in wanted.items()]}))
        goal = message_class(channels[fox.SCENE_GOAL]["schemaName"],
                             base64.b64decode(channels[fox.SCENE_GOAL]["schema"]))
        while set(got["by_topic"]) != set(wanted.values()):
            frame = await asyncio.wait_for(ws.recv(), 10)
            if not (isinstance(frame, bytes) and frame[0] == MESSAGE_DATA):
                continue
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            topic, payload = wanted[sub], frame[13:]
            if topic == fox.SCENE_GOAL and not decode_strict(goal, payload)["entities"]:
                continue  # a deletion (an earlier goal's end)
            if topic == fox.TF and topic not in got["by_topic"]:
                got["goal_id"] = http.post("/api/goals", json={"position": near_goal()}
                                           ).json()["id"]
            got["by_topic"].setdefault(topic, (log_time, payload))
    return got


def test_a_foxglove_client_gets_server_info_channels_and_transforms(tmp_path) -> None:
    fport = free_port()
    with serve_running("--controller", "baseline", "--foxglove-port", str(fport),
                       env={"SLOSHLESS_DATA_DIR": str(tmp_path)}) as (proc, http, port):
        got = asyncio.run(_session(fport, http))
    assert "serverInfo" == got["server_info"]["op"] and got["server_info"]["name"] == "sloshless"
    channels = got["channels"]
    assert set(fox.FOXGLOVE_TOPICS) | {fox.ROBOT_DESCRIPTION, "/telemetry"} <= set(channels)
    for topic, message_type in fox.FOXGLOVE_TOPICS.items():
        ch, sdk = channels[topic], message_type.get_schema()
        assert (ch["encoding"], ch["schemaName"]) == ("protobuf", sdk.name)
        assert base64.b64decode(ch["schema"]) == bytes(sdk.data)

    def decoded(topic: str) -> dict:
        ch = channels[topic]
        log_time, payload = got["by_topic"][topic]
        assert log_time > 0
        return decode_strict(message_class(ch["schemaName"], base64.b64decode(ch["schema"])),
                             payload)

    robot = RobotModel()
    assert {t["child_frame_id"] for t in decoded(fox.TF)["transforms"]} == set(
        fox.RobotTree(robot).links)
    (entity,) = decoded(fox.SCENE_GOAL)["entities"]
    assert entity["id"] == f"goal/{got['goal_id']}"
    assert [entity["spheres"][0]["pose"]["position"][k] for k in "xyz"] == pytest.approx(
        near_goal())
    assert json.loads(got["by_topic"][fox.ROBOT_DESCRIPTION][1]) == {"data": robot.urdf}


def test_the_setting_is_off_by_default_and_checked() -> None:
    assert Settings().foxglove_port is None
    with pytest.raises(ValueError, match="foxglove_port"):
        Settings(foxglove_port=70000)


def test_a_taken_foxglove_port_is_one_line_before_the_loop_starts(tmp_path) -> None:
    import os
    import socket
    import subprocess
    import sys
    from pathlib import Path

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        env = {k: v for k, v in os.environ.items() if not k.startswith("SLOSHLESS_")}
        env["SLOSHLESS_DATA_DIR"] = str(tmp_path)
        r = subprocess.run([str(Path(sys.executable).with_name("sloshless")), "serve", "--port",
                            "0", "--no-viewer", "--foxglove-port", str(busy)],
                           capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 2
    assert r.stderr.strip() == (f"sloshless serve: error: --foxglove-port: cannot listen on "
                                f"127.0.0.1:{busy}: Address already in use")
