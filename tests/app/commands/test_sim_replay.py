"""``sloshless sim replay``: the retimed violent dash replays on the twin without a spill and
with less than 5 mm of slip; the original spills there (exit 1); bad input exits 2."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from sloshless.app.cli import main

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))


def test_retimed_violent_dash_replays_without_spill_or_slip(tmp_path, capsys) -> None:
    out = tmp_path / "dash_retimed.json"
    assert main(["retime", str(EXAMPLES / "violent_dash.json"), "--out", str(out),
                 "--no-uniform"]) == 0
    capsys.readouterr()
    assert main(["sim", "replay", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["passes"] is True and report["spilled"] is False
    assert report["max_slip_mm"] <= 5.0 and report["fell"] is False
    (cup,) = report["objects"]
    assert cup["ok"] and cup["liquid"] and cup["min_spill_margin"] > 0.0
    # the twin tracks the file: sub-millimetre, sub-milliradian
    assert report["max_base_error_m"] < 1e-3 and report["max_joint_error_rad"] < 1e-3
    assert report["simulated_s"] >= report["duration_s"]


def test_original_violent_dash_spills_on_the_twin(capsys) -> None:
    assert main(["sim", "replay", str(EXAMPLES / "violent_dash.json")]) == 1
    out = capsys.readouterr().out
    assert "FAILS" in out and "SPILLED" in out


def test_bad_input_exit_2_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"joint_names": ["nope"], "points": []}))
    for argv in (["sim", "replay", str(bad)], ["sim", "replay", str(tmp_path / "missing.json")],
                 ["sim", "replay", str(EXAMPLES / "gentle_carry.json"), "--max-slip-mm", "0"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("sloshless sim replay: error:")
