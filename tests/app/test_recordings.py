"""Recordings through the API on a fake robot: the run is recorded to MCAP (telemetry,
commands, goals, e-stops, the predicted path's channel), listed and downloaded; ids are checked;
files a crash cut off are recovered; retention deletes the oldest."""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from sloshless.app.recordings import RecordingDirectory
from sloshless.app.settings import RecordingSettings, Settings
from sloshless.controller.kinematics import RobotModel
from sloshless.sims import foxglove_scene as fox
from sloshless.sims.recording import McapRecorder, is_finished, read_messages
from tests.app.conftest import make_client
from tests.app.fakes import FakeBridge
from tests.app.helpers import near_goal, wait_for
from tests.foxglove_schemas import decode_strict, message_class


def _settings(tmp_path: Path, **recording) -> Settings:
    return Settings(viewer=False, controller="fake", controller_builds="thread", data_dir=tmp_path,
                    recording=RecordingSettings(flush_s=0.1, **recording))


def test_a_run_is_recorded_listed_and_downloaded(tmp_path: Path) -> None:
    settings = _settings(tmp_path)
    with make_client(settings, FakeBridge()) as client:
        goal = client.post("/api/goals", json={"position": near_goal()}).json()
        wait_for(lambda: client.get(f"/api/goals/{goal['id']}").json()["status"] == "reached")
        client.post("/api/estop")
        client.post("/api/estop/release")
        listing = client.get("/api/recordings").json()
        (rec,) = listing["recordings"]
        assert rec["recording"] and not rec["finished"] and listing["enabled"]
        assert listing["max_total_bytes"] == settings.recording.max_total_bytes
        live = wait_for(lambda: (r := client.get(f"/api/recordings/{rec['id']}")).content[:8]
                        == b"\x89MCAP0\r\n" and len(r.content) > 1000 and r)
        assert live.headers["content-type"] == "application/octet-stream"
        live_topics = {m.topic for m in read_messages(_save(tmp_path, live.content))}
        assert {"/telemetry", "/commands", "/goals"} <= live_topics  # readable while written
    path = tmp_path / "recordings" / f"{rec['id']}.mcap"
    assert is_finished(path)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert topics == {"/telemetry": "sloshless.TelemetryFrame", "/commands": "sloshless.Command",
                      "/goals": "sloshless.GoalEvent", "/estop": "sloshless.Estop",
                      "/faults": "sloshless.Fault",
                      "/controller/predicted_path": "foxglove.PosesInFrame",
                      "/tf": "foxglove.FrameTransforms", "/scene/payload": "foxglove.SceneUpdate",
                      "/scene/obstacles": "foxglove.SceneUpdate",
                      "/scene/goal": "foxglove.SceneUpdate",
                      "/robot_description": "std_msgs/String"}
    msgs = list(read_messages(path))
    by = {t: [m.data for m in msgs if m.topic == t] for t in topics}
    _check_foxglove_topics(by, summary, goal["id"])
    assert [g["status"] for g in by["/goals"] if g["id"] == goal["id"]] == [
        "pending", "active", "reached"]
    assert [(e["engaged"], e["reason"]) for e in by["/estop"]] == [(True, "e-stop"),
                                                                    (False, "released")]
    assert {"brake", "fake"} <= {c["source"] for c in by["/commands"]}
    seqs = [f["seq"] for f in by["/telemetry"]]
    assert len(seqs) > 10 and all(b > a for a, b in zip(seqs, seqs[1:], strict=False))
    assert len(by["/commands"]) >= len(seqs)  # 50 Hz frames, a command every 100 Hz tick


def _check_foxglove_topics(by: dict, summary, goal_id: str) -> None:
    """The service's Foxglove topics, derived from its frames and goal events: a transform for
    every link with each frame, each object an entity, the goal drawn then deleted; all decoded
    with the schemas Foxglove's SDK registers."""
    schema = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    dec = {t: message_class(schema[t].name, schema[t].data) for t in fox.FOXGLOVE_TOPICS}
    for t in fox.FOXGLOVE_TOPICS:
        assert schema[t].data == fox.FOXGLOVE_TOPICS[t].get_schema().data
    links = set(fox.RobotTree(RobotModel()).links)
    tfs = [decode_strict(dec["/tf"], d) for d in by["/tf"]]
    assert len(tfs) == len(by["/telemetry"])
    assert all({t["child_frame_id"] for t in m["transforms"]} == links for m in tfs)
    last_tf = {t["child_frame_id"]: t for t in tfs[-1]["transforms"]}["base_link"]
    assert last_tf["translation"]["x"] == pytest.approx(by["/telemetry"][-1]["base"]["x"])
    names = {o["name"] for o in by["/telemetry"][-1]["objects"]}
    for d in by["/scene/payload"]:
        upd = decode_strict(dec["/scene/payload"], d)
        assert {e["id"] for e in upd["entities"]} == {f"payload/{n}" for n in names}
    goal_updates = [decode_strict(dec["/scene/goal"], d) for d in by["/scene/goal"]]
    assert [[e["id"] for e in u["entities"]] for u in goal_updates][0] == [f"goal/{goal_id}"]
    assert goal_id in str(goal_updates[-1]["deletions"])  # reached: deleted
    assert by["/robot_description"] == [{"data": RobotModel().urdf}]
    plans = [decode_strict(dec["/controller/predicted_path"], d)
             for d in by["/controller/predicted_path"]]
    stamps = [m["transforms"][0]["timestamp"] for m in tfs] + [p["timestamp"] for p in plans]
    assert plans and all(not s.startswith("1970") for s in stamps)  # log (Unix) time, not t


def _save(tmp_path: Path, content: bytes) -> Path:
    p = tmp_path / "download.mcap"
    p.write_bytes(content)
    return p


def test_bad_and_unknown_ids(tmp_path: Path) -> None:
    with make_client(_settings(tmp_path), FakeBridge()) as client:
        (tmp_path / "secret.txt").write_text("not yours")
        for bad in ("..%2Fsecret.txt", "..", ".hidden", "a.b", "x" * 101):
            r = client.get(f"/api/recordings/{bad}")
            assert r.status_code in (404, 422), (bad, r.status_code)
            assert b"not yours" not in r.content
        r = client.get("/api/recordings/nope")
        assert r.status_code == 404 and "no recording 'nope'" in r.json()["detail"]


def test_recording_can_be_off(tmp_path: Path) -> None:
    settings = _settings(tmp_path, enabled=False)
    with make_client(settings, FakeBridge()) as client:
        assert client.get("/api/recordings").json()["recordings"] == []
        assert client.get("/api/recordings/x").status_code == 503
    assert not (tmp_path / "recordings").exists()


def test_a_file_left_by_a_crash_is_recovered_at_start(tmp_path: Path) -> None:
    directory = tmp_path / "recordings"
    rec = McapRecorder(directory / "20260101T000000Z-abcdef.mcap", flush_s=0.05)
    rec.add_channel("/x", "test.X", {"type": "object"})
    for i in range(50):
        rec.log("/x", {"i": i}, i)
    wait_for(lambda: len(list(read_messages(rec.path))) == 50)
    crashed = directory / "crashed.mcap"
    crashed.write_bytes(rec.path.read_bytes())  # a copy taken while it was still open
    rec.close()
    with make_client(_settings(tmp_path), FakeBridge()) as client:
        items = {r["id"]: r for r in client.get("/api/recordings").json()["recordings"]}
        assert items["crashed"]["recovered"] and items["crashed"]["finished"]
        data = client.get("/api/recordings/crashed").content
    with io.BytesIO(data) as f:
        assert len(list(make_reader(f).iter_messages())) == 50


def test_retention_deletes_the_oldest(tmp_path: Path) -> None:
    directory = tmp_path / "recordings"
    directory.mkdir()
    now = time.time()
    for i, age_days in enumerate((40, 3, 2, 1)):
        p = directory / f"old{i}.mcap"
        with McapRecorder(p) as rec:
            rec.add_channel("/x", "test.X", {"type": "object"})
            rec.log("/x", {"pad": os.urandom(600_000).hex()}, 0)  # ~600 kB each
        os.utime(p, (now - age_days * 86400, now - age_days * 86400))
    d = RecordingDirectory(directory, RecordingSettings(max_total_bytes=1_500_000,
                                                        keep_days=30))
    deleted = d.apply_retention()
    assert deleted == ["old0", "old1"]  # too old; then the oldest until within 1.5 MB
    assert sorted(p.stem for p in directory.glob("*.mcap")) == ["old2", "old3"]


def test_faults_are_recorded_when_they_appear_and_clear(tmp_path: Path) -> None:
    bridge = FakeBridge()
    with make_client(_settings(tmp_path), bridge) as client:
        wait_for(lambda: client.get("/api/state").status_code == 200)
        bridge.ok = False  # until the loop has seen it (its frame says so)
        wait_for(lambda: client.get("/api/state").json()["bridge"]["ok"] is False)
        bridge.ok = True
        wait_for(lambda: client.get("/api/state").json()["bridge"]["ok"] is True)
        rec_id = client.get("/api/recordings").json()["recordings"][0]["id"]
    faults = [m.data for m in read_messages(tmp_path / "recordings" / f"{rec_id}.mcap",
                                            topics=["/faults"])]
    assert [(f["active"], f["source"]) for f in faults] == [(True, "bridge"), (False, "bridge")]
    assert faults[0]["message"] and faults[1]["message"] == faults[0]["message"]
