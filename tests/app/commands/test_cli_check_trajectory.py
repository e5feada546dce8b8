"""``sloshless check-trajectory``: verdict JSON, exit codes, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from app.cli import main

EXAMPLES = Path(str(resources.files("controller.data").joinpath("examples")))
KEYS = {"spills", "min_spill_margin", "max_slosh_deg", "violations", "duration_s"}


def test_gentle_file_passes_with_exit_0(capsys) -> None:
    assert main(["check-trajectory", str(EXAMPLES / "gentle_carry.json"), "--rate", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= out.keys() and out["spills"] is False and out["violations"] == []


def test_violent_file_spills_with_exit_1(capsys) -> None:
    assert main(["check-trajectory", str(EXAMPLES / "violent_dash.json"), "--pretty"]) == 1
    text = capsys.readouterr().out
    out = json.loads(text)
    assert "\n  " in text  # --pretty indents
    assert out["spills"] is True
    first = out["violations"][0]
    assert first["kind"] == "spill" and first["first_time_s"] > 0
    assert {"kind", "first_time_s", "count", "duration_s", "worst"} <= first.keys()


@pytest.mark.parametrize(("argv", "needle"), [
    (["missing.json"], "missing.json: cannot read"),
    ([str(EXAMPLES / "gentle_carry.json"), "--rate", "10"], "--rate"),
    ([str(EXAMPLES / "gentle_carry.json"), "--settle", "nan"], "--settle"),
    ([str(EXAMPLES / "gentle_carry.json"), "--mu-margin", "abc"], "--mu-margin"),
])
def test_bad_input_exit_2_one_line(capsys, argv, needle) -> None:
    assert main(["check-trajectory", *argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1 and needle in lines[0]


def test_bad_file_via_stdin_no_traceback() -> None:
    data = json.loads((EXAMPLES / "gentle_carry.json").read_text())
    data["points"][1]["positions"] = data["points"][1]["positions"][:-1]
    proc = subprocess.run([sys.executable, "-m", "app.cli", "check-trajectory", "-"],
                          input=json.dumps(data), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "stdin: points.1.positions" in proc.stderr and "Traceback" not in proc.stderr
