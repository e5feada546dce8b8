"""``sloshless slosh``: the JSON it prints and its errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from sloshless.app.cli import main
from sloshless.controller.cup import GRAVITY

KEYS = {"natural_frequency_hz", "damping_ratio", "static_tilt_deg", "peak_slosh_deg",
        "final_slosh_deg", "peak_wall_rise_m", "freeboard_m", "spilled"}


def _json(capsys, *argv: str) -> dict:
    assert main(["slosh", *argv, "--json"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    return json.loads(out)


def test_step_response_json(capsys) -> None:
    out = _json(capsys, "--radius", "0.035", "--height", "0.1", "--fill", "0.07",
                "--accel", "1.5", "--damping", "0.05")
    assert KEYS <= out.keys()
    omega = math.sqrt(GRAVITY * 1.84118 / 0.035 * math.tanh(1.84118 * 0.07 / 0.035))
    assert out["natural_frequency_hz"] == pytest.approx(omega / (2 * math.pi))
    assert out["damping_ratio"] == 0.05
    static = math.degrees(math.atan(1.5 / GRAVITY))
    assert out["static_tilt_deg"] == pytest.approx(static)
    assert 1.7 * static < out["peak_slosh_deg"] < 2.0 * static  # damped overshoot
    assert out["final_slosh_deg"] == pytest.approx(static, abs=0.3)  # 5 s: ~45 periods, decayed
    assert out["freeboard_m"] == pytest.approx(0.03)
    assert out["peak_wall_rise_m"] == pytest.approx(
        0.035 * math.tan(math.radians(out["peak_slosh_deg"])))
    assert out["spilled"] is False and out["min_spill_margin"] > 0


def test_hard_step_spills_and_default_damping_is_viscous(capsys) -> None:
    out = _json(capsys, "--accel", "6")
    assert out["spilled"] is True and out["spill_count"] >= 1
    assert out["peak_wall_rise_m"] > out["freeboard_m"]
    assert 0.003 < out["damping_ratio"] < 0.01
    assert out["cup_slides"] is True  # 6 m/s^2 > mu g on the default cup


def test_violent_step_still_prints_strict_json(capsys) -> None:
    """Past 90 deg the wall rise is infinite: JSON has no Infinity, so it is null."""
    assert main(["slosh", "--accel", "50", "--duration", "1", "--json"]) == 0

    def refuse(name: str):
        raise AssertionError(f"non-standard JSON constant {name}")

    out = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert out["spilled"] is True and out["peak_slosh_deg"] > 90.0
    assert out["peak_wall_rise_m"] is None


def test_human_readable_output(capsys) -> None:
    assert main(["slosh", "--accel", "0.5", "--duration", "0.5"]) == 0
    assert "natural_frequency_hz" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "flag"), [
    (["--radius", "-0.1"], "--radius"),
    (["--fill", "0.2", "--height", "0.1"], "--fill"),
    (["--accel", "nan"], "--accel"),
    (["--radius", "abc"], "--radius"),
    (["--damping", "1.5"], "--damping"),
    (["--fill", "0"], "--fill"),
    (["--dt", "0"], "--dt"),
    (["--duration", "inf"], "--duration"),
    (["--radius", "0.001"], "--radius"),
    (["--radius", "0.2", "--fill", "1e-5"], "--fill"),  # too shallow for the damping estimate
])
def test_bad_arguments_give_one_line_naming_the_argument(capsys, argv, flag) -> None:
    assert main(["slosh", *argv, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and flag in lines[0] and "Traceback" not in captured.err


def test_console_script_exit_code_without_traceback() -> None:
    proc = subprocess.run([sys.executable, "-m", "sloshless.app.cli", "slosh", "--fill", "0.2",
                           "--json"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "--fill" in proc.stderr and "Traceback" not in proc.stderr
