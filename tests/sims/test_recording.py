"""MCAP recording: what is written reads back, a file cut off mid-write still opens and is
recovered whole, files split at their size limit, and logging never blocks."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest
from foxglove.messages import PosesInFrame
from mcap.reader import make_reader

from sloshless.sims import record_messages as topics
from sloshless.sims.recording import McapRecorder, inline_refs, is_finished, read_messages, recover
from tests.foxglove_schemas import decode_strict, message_class

SCHEMA = {"type": "object", "properties": {"i": {"type": "integer"}, "x": {"type": "number"}}}


def _wait(cond, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def test_messages_read_back_with_their_schema(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with McapRecorder(path, flush_s=0.05) as rec:
        rec.add_channel("/x", "test.X", SCHEMA)
        for i in range(200):
            assert rec.log("/x", {"i": i, "x": i * 0.5}, log_time_ns=i * 10_000_000)
        assert not rec.log("/undeclared", {"i": 0}, 0)  # dropped, counted
    assert is_finished(path) and rec.stats.written == 200 and rec.stats.dropped == 1
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 200
        (schema,) = summary.schemas.values()
        assert schema.encoding == "jsonschema" and json.loads(schema.data) == SCHEMA
        (channel,) = summary.channels.values()
        assert channel.topic == "/x" and channel.message_encoding == "json"
    got = list(read_messages(path))
    assert [m.data["i"] for m in got] == list(range(200))
    assert got[-1].log_time_ns == 199 * 10_000_000


def test_a_file_cut_off_mid_write_opens_and_is_recovered(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, flush_s=0.05)
    rec.add_channel("/x", "test.X", SCHEMA)
    for i in range(100):
        rec.log("/x", {"i": i}, i)
    _wait(lambda: len(list(read_messages(path))) == 100)  # flushed while still open
    cut = tmp_path / "cut.mcap"
    shutil.copy(path, cut)  # what a kill -9 leaves: chunks, no summary, no footer
    rec.close()
    assert not is_finished(cut)
    size = cut.stat().st_size
    with open(cut, "r+b") as f:  # and cut inside the last record, as a crash mid-write would
        f.write(b"")
        f.seek(size)
        f.write(b"\x05" + b"\x00" * 20)  # the start of a record that never got written
    assert [m.data["i"] for m in read_messages(cut)] == list(range(100))
    assert recover(cut) == 100
    assert is_finished(cut)
    with open(cut, "rb") as f:
        msgs = list(make_reader(f).iter_messages())
    assert [json.loads(m.data)["i"] for _, _, m in msgs] == list(range(100))
    assert recover(cut) == 100  # a finished file is left as it is


def test_recover_keeps_only_whole_chunks(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    rec = McapRecorder(path, flush_s=0.05)
    rec.add_channel("/x", "test.X", SCHEMA)
    rec.log("/x", {"i": 0}, 0)
    _wait(lambda: len(list(read_messages(path))) == 1)
    first = path.stat().st_size
    rec.log("/x", {"i": 1}, 1)
    _wait(lambda: path.stat().st_size > first)
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    rec.close()
    cut.write_bytes(data[: first + (len(data) - first) // 2])  # half of the second chunk
    assert recover(cut) == 1 and [m.data["i"] for m in read_messages(cut)] == [0]


def test_not_mcap_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(Exception, match="not an MCAP file"):
        recover(bad)


def test_files_split_at_their_size_limit(tmp_path: Path) -> None:
    names = iter(f"part{i}.mcap" for i in range(100))
    rec = McapRecorder(lambda: tmp_path / next(names), flush_s=0.02, max_file_bytes=3000)
    rec.add_channel("/x", "test.X", SCHEMA)
    for i in range(300):
        rec.log("/x", {"i": i, "pad": "x" * 40}, i)
        if i % 50 == 49:
            time.sleep(0.05)  # let the writer flush (the limit is checked at each flush)
    rec.close()
    files = rec.stats.files
    assert len(files) >= 2 and all(is_finished(f) for f in files)
    got = [m.data["i"] for f in files for m in read_messages(f)]
    assert got == list(range(300))


def test_recording_goes_on_when_retention_deletes_a_file_of_the_run(tmp_path: Path) -> None:
    """The service's retention deletes the oldest files, this run's too, when it starts the next
    one: the writer went on stat'ing them and died (found by ``bench load --minutes`` with
    small limits: nothing recorded after the second split)."""
    names = iter(f"part{i}.mcap" for i in range(100))

    def next_path() -> Path:  # as RecordingDirectory's: retention, then the next file
        for old in sorted(tmp_path.glob("part*.mcap"))[:-1]:
            old.unlink()
        return tmp_path / next(names)

    rec = McapRecorder(next_path, flush_s=0.02, max_file_bytes=3000)
    rec.add_channel("/x", "test.X", SCHEMA)
    for i in range(600):
        rec.log("/x", {"i": i, "pad": "x" * 40}, i)
        if i % 25 == 24:
            time.sleep(0.05)  # let the writer flush (the limit is checked at each flush)
    rec.close()
    assert rec.stats.error == "" and len(rec.stats.files) >= 4
    kept = [m.data["i"] for f in rec.stats.files if f.exists() for m in read_messages(f)]
    assert kept[-1] == 599  # recorded to the end
    assert rec.stats.bytes > sum(p.stat().st_size for p in tmp_path.glob("part*.mcap"))


def test_a_fixed_path_stops_at_its_size_limit(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "a.mcap", flush_s=0.02, max_file_bytes=2000)
    rec.add_channel("/x", "test.X", SCHEMA)
    rec.log("/x", {"pad": "x" + os.urandom(4000).hex()}, 0)  # incompressible
    _wait(lambda: rec._full)
    assert not rec.log("/x", {"i": 1}, 1)
    rec.close()
    assert [m.data["pad"][:1] for m in read_messages(tmp_path / "a.mcap")] == ["x"]


def test_log_never_blocks_when_the_queue_is_full(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "a.mcap", queue_size=10)
    rec.add_channel("/x", "test.X", SCHEMA)
    gate = __import__("threading").Event()
    rec.log("/x", lambda: gate.wait() and b"{}", 0)  # the writer is stuck encoding this one
    t0 = time.perf_counter()
    results = [rec.log("/x", {"i": i}, i) for i in range(1000)]
    elapsed = time.perf_counter() - t0
    gate.set()
    rec.close()
    assert results.count(False) >= 980 and rec.stats.dropped >= 980
    assert elapsed < 5.0  # (not a timing assert on speed: only that nothing waited on the writer)


def test_channel_schemas_are_flat() -> None:
    from sloshless.app.schemas import (
        TelemetryFrame,  # the service's frame: the biggest schema recorded
    )
    from sloshless.sims.recording import model_schema

    text = json.dumps(model_schema(TelemetryFrame))
    assert "$ref" not in text and "$defs" not in text
    assert inline_refs({"$defs": {"A": {"type": "number"}},
                        "properties": {"a": {"$ref": "#/$defs/A", "description": "m"}}}) == {
        "properties": {"a": {"type": "number", "description": "m"}}}


def test_event_messages_encode(tmp_path: Path) -> None:
    from sloshless.controller.interface import Command

    path = tmp_path / "e.mcap"
    with McapRecorder(path) as rec:
        topics.declare_event_channels(rec)
        rec.log(topics.COMMANDS, topics.command_msg(1.0, Command.zero(), "zero"), 1)
        rec.log(topics.PREDICTED_PATH, topics.predicted_path_msg(1.5, [[0, 0, 1], [1, 2, 3]]), 2)
    cmd, path_msg = list(read_messages(path))
    assert cmd.data == {"t": 1.0, "v": 0.0, "omega": 0.0, "dq": [0.0] * 6, "source": "zero"}
    schema = PosesInFrame.get_schema()  # Foxglove's, as its SDK registers it
    assert path_msg.schema_name == schema.name == "foxglove.PosesInFrame"
    plan = decode_strict(message_class(schema.name, schema.data), path_msg.data)
    assert plan["timestamp"] == "1970-01-01T00:00:01.500Z" and plan["frame_id"] == "world"
    assert plan["poses"][1]["position"] == {"x": 1.0, "y": 2.0, "z": 3.0}


def test_foxglove_channels_attachments_latched_and_derived_messages(tmp_path: Path) -> None:
    """A Foxglove-schema channel, an attachment and a latched message are in every file of a
    split recording; a derivation writes its messages on the writer thread; one that raises is
    counted and recording goes on."""
    from foxglove.messages import Vector3

    n = iter(range(100))
    rec = McapRecorder(lambda: tmp_path / f"r{next(n)}.mcap", max_file_bytes=4096, flush_s=0.05)
    rec.add_foxglove_channel("/v", Vector3)
    rec.add_channel("/desc", "std_msgs/String", {"type": "object"})
    rec.add_channel("/src", "Src", SCHEMA)
    rec.add_attachment("robot.urdf", b"<robot/>", "application/xml")
    rec.log("/desc", {"data": "urdf"}, 0, latched=True)

    def derive(data: bytes, t: int) -> list:
        i = json.loads(data)["i"]
        if i == 3:
            raise RuntimeError("bad frame")
        return [("/v", Vector3(x=float(i), y=0.0, z=-1.0))]

    rec.derive("/src", derive)
    for i in range(200):
        rec.log("/src", {"i": i, "x": 0.5}, i, i)
        if i in (99, 199):  # the size limit is checked at each flush
            _wait(lambda k=i // 100 + 2: len(rec.stats.files) >= k)
    rec.close()
    assert len(rec.stats.files) > 1 and rec.derive_errors == 1
    cls = message_class(Vector3.get_schema().name, Vector3.get_schema().data)
    xs = []
    for f in rec.stats.files:
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            assert [(a.name, a.data) for a in reader.iter_attachments()] == [
                ("robot.urdf", b"<robot/>")]
        msgs = list(read_messages(f))
        assert [m.data for m in msgs if m.topic == "/desc"] == [{"data": "urdf"}]
        xs += [decode_strict(cls, m.data)["x"] for m in msgs if m.topic == "/v"]
    assert xs == [float(i) for i in range(200) if i != 3]
    cut = tmp_path / "cut.mcap"  # a file its writer never finished keeps its attachment
    data = rec.stats.files[0].read_bytes()
    cut.write_bytes(data[: len(data) * 3 // 4])
    recover(cut)
    with open(cut, "rb") as fh:
        assert [a.name for a in make_reader(fh).iter_attachments()] == ["robot.urdf"]
