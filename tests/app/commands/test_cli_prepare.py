"""``sloshless prepare``: builds the scenarios' controllers into the cache; bad input: one line."""

from __future__ import annotations

import json

from sloshless.app.cli import main


def test_prepare_builds_into_the_cache_and_reports(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("SLOSHLESS_CACHE_DIR", str(tmp_path))
    assert main(["prepare", "straight-2m", "--controller", "baseline", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["built"] == 1 and out["failed"] == 0
    assert out["results"][0]["scenario"] == "straight-2m"
    assert out["results"][0]["controller"] == "baseline"


def test_prepare_refuses_a_missing_scenario_in_one_line(capsys) -> None:
    assert main(["prepare", "no-such-scenario"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("sloshless prepare: error:") and "no-such-scenario" in err
    assert len(err.splitlines()) == 1


def test_prepare_reports_a_scenario_that_cannot_be_built(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ncontroller: nmpc\ncontroller_config:\n  nmpc:\n"
                   "    horizon_steps: 0\ngoals:\n  - position: [1.0, 0.0, 0.75]\n")
    assert main(["prepare", str(bad), "--jobs", "1"]) == 1
    err = capsys.readouterr().err.strip()
    assert "bad" in err and "error" in err and len(err.splitlines()) == 1
