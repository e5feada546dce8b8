"""``sloshless retime``: the retimed file passes check-trajectory; the report; bad input."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import pytest

from sloshless.app.cli import main

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))
KEYS = {"duration_s", "original_duration_s", "uniform_scaling_duration_s", "optimal_duration_s",
        "solve_ms", "passes", "objects"}


def test_violent_dash_retimed_passes_check_trajectory(tmp_path, capsys) -> None:
    out = tmp_path / "dash_retimed.json"
    assert main(["retime", str(EXAMPLES / "violent_dash.json"), "--out", str(out),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert KEYS <= report.keys() and report["passes"] is True
    assert report["optimal_duration_s"] is None  # not asked for
    assert report["original_passes"] is False
    assert report["duration_s"] < report["uniform_scaling_duration_s"]
    assert all(o["ok"] for o in report["objects"])
    written = json.loads(out.read_text())
    assert written["cup"] == json.loads((EXAMPLES / "violent_dash.json").read_text())["cup"]
    assert main(["check-trajectory", str(out)]) == 0
    verdict = json.loads(capsys.readouterr().out)
    assert verdict["spills"] is False and all(o["ok"] for o in verdict["objects"])
    assert verdict["duration_s"] == pytest.approx(report["duration_s"], abs=1e-6)


def test_without_out_the_retimed_file_is_printed_in_the_input_style(tmp_path, capsys) -> None:
    data = json.loads((EXAMPLES / "gentle_carry.json").read_text())  # ROS 1 {secs, nsecs}
    assert main(["retime", str(EXAMPLES / "gentle_carry.json"), "--no-uniform"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["joint_names"] == data["joint_names"]
    assert set(printed["points"][1]["time_from_start"]) == {"secs", "nsecs"}
    assert all(len(p["accelerations"]) == len(data["joint_names"]) for p in printed["points"])


def _bad(data: dict, tmp_path: Path) -> str:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data).replace('"NAN"', "NaN"))
    return str(path)


def _gentle() -> dict:
    return json.loads((EXAMPLES / "gentle_carry.json").read_text())


def _unknown_joint() -> dict:
    d = _gentle()
    d["joint_names"][3] = "elbow"
    return d


def _backwards() -> dict:
    d = _gentle()
    d["points"][3]["time_from_start"] = {"secs": 1, "nsecs": 0}
    return d


def _nan() -> dict:
    d = _gentle()
    d["points"][2]["positions"][0] = "NAN"
    return d


def _outside_limits() -> dict:
    d = _gentle()
    d["points"][4]["positions"][d["joint_names"].index("j2n6s300_joint_2")] = 0.3
    return d


@pytest.mark.parametrize(("make", "needle"), [
    (_unknown_joint, "unknown joints ['elbow']"),
    (_backwards, "time must increase strictly"),
    (_nan, "finite"),
    (_outside_limits, "j2n6s300_joint_2"),
])
def test_bad_input_exit_2_one_line(tmp_path, capsys, make, needle) -> None:
    assert main(["retime", _bad(make(), tmp_path), "--no-uniform"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1 and needle in lines[0]
    assert lines[0].startswith("sloshless retime: error: ")


def test_missing_file_and_bad_payload_exit_2(capsys) -> None:
    assert main(["retime", "missing.json"]) == 2
    assert "missing.json: cannot read" in capsys.readouterr().err
    assert main(["retime", str(EXAMPLES / "gentle_carry.json"), "--payload", "nowhere"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--payload" in err[0]
