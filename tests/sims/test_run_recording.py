"""``sloshless sim run --record``: the runner's loop, recorded by a loop hook, reads back with
the mcap reader (every tick's telemetry and command, the goal given and reached)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from sloshless.app.cli import main
from sloshless.sims.run_recording import dataclass_schema
from sloshless.sims.telemetry import TwinTelemetry


@pytest.mark.slow
def test_sim_run_records_every_tick(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run.mcap"
    assert main(["sim", "run", "sims/scenarios/straight-2m.yaml", "--controller", "baseline",
                 "--json", "--no-progress", "--record", str(out)]) == 0
    result = json.loads(capsys.readouterr().out)
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: json.loads(summary.schemas[c.schema_id].data)
                   for c in summary.channels.values() if c.message_encoding == "json"}
        msgs: dict[str, list] = {}
        for _, ch, m in reader.iter_messages():
            if ch.message_encoding == "json":  # the Foxglove topics: test_foxglove_recording
                msgs.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    steps = result["control_steps"]
    assert len(msgs["/telemetry"]) == steps and len(msgs["/commands"]) == steps
    tel = [d for _, d in msgs["/telemetry"]]
    assert set(tel[0]) == set(schemas["/telemetry"]["properties"])
    assert [round(ns * 1e-9, 6) for ns, _ in msgs["/telemetry"]] == [round(d["t"], 6) for d in tel]
    goals = [(d["status"], d["t"]) for _, d in msgs["/goals"]]
    (g,) = result["goals"]
    assert goals[0] == ("active", 0.0) and goals[1][0] == "reached"
    assert abs(goals[1][1] - g["time_s"]) < 1e-6
    assert abs(tel[-1]["p_world_tray"][0] - g["position"][0]) < 0.02  # it got there
    assert {d["source"] for _, d in msgs["/commands"]} == {"baseline"}


def test_record_to_an_unwritable_place_is_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "missing" / "x" / "run.mcap"
    (tmp_path / "missing").write_text("a file, not a directory")
    assert main(["sim", "run", "sims/scenarios/straight-2m.yaml", "--controller", "baseline",
                 "--no-progress", "--record", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sloshless sim run: error: --record ") and "\n" not in err


def test_the_telemetry_schema_follows_the_dataclass() -> None:
    schema = dataclass_schema(TwinTelemetry)
    props = schema["properties"]
    assert props["q"] == {"type": "array", "items": {"type": "number"}}
    assert props["cup_fell"] == {"type": "boolean"}
    assert props["objects"]["items"]["properties"]["spill_margin"] == {"type": ["number", "null"]}
