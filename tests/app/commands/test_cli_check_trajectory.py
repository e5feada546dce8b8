"""``sloshless check-trajectory``: verdict JSON, exit codes, errors."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from sloshless.app.cli import main

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))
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
    proc = subprocess.run([sys.executable, "-m", "sloshless.app.cli", "check-trajectory", "-"],
                          input=json.dumps(data), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "stdin: points.1.positions" in proc.stderr and "Traceback" not in proc.stderr


def test_a_dash_from_full_speed_is_a_verdict_exit_1(tmp_path, capsys) -> None:
    """A MoveIt-style base dash timed uniformly from full speed (2 m/s at every point, the
    first included): a spill at its start and a velocity step, not bad input."""
    data = json.loads((EXAMPLES / "gentle_carry.json").read_text())
    names, home = data["joint_names"], data["points"][0]["positions"]
    x = names.index("base_x")
    points = []
    for k in range(11):
        pos = list(home)
        pos[x] = 0.2 * k
        vel = [0.0] * len(names)
        vel[x] = 2.0
        points.append({"positions": pos, "velocities": vel, "time_from_start": 0.1 * k})
    path = tmp_path / "dash.json"
    path.write_text(json.dumps({"joint_names": names, "points": points}))
    assert main(["check-trajectory", str(path), "--rate", "250"]) == 1
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert captured.err == "" and out["water_spilled"] is True
    kinds = {v["kind"]: v for v in out["violations"]}
    assert kinds["velocity_step"]["first_time_s"] == 0.0
    assert 0.0 < kinds["spill"]["first_time_s"] < 0.05 and kinds["spill"]["object"] == "cup"


def test_the_joints_are_the_robot_files(tmp_path, capsys) -> None:
    """``--robot``: a Gen3 (7 joints) arm motion passes on the Gen3's file; the Jaco2's file on
    the Gen3 is exit 2 naming the joints it does not have."""
    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.robot_description import ROBOTS_DIR, load_robot_description

    gen3_file = ROBOTS_DIR / "jackal-gen3.yaml"
    gen3 = RobotModel(load_robot_description(gen3_file))
    q0 = list(gen3.home)
    q1 = [q0[0] + 0.2, *q0[1:]]
    traj = {"joint_names": list(gen3.joint_names),
            "points": [{"positions": q0, "velocities": [0.0] * 7, "time_from_start": 0.0},
                       {"positions": q1, "velocities": [0.0] * 7, "time_from_start": 3.0}]}
    path = tmp_path / "gen3.json"
    path.write_text(json.dumps(traj))
    assert main(["check-trajectory", str(path), "--robot", str(gen3_file)]) == 0
    assert json.loads(capsys.readouterr().out)["spills"] is False
    assert main(["check-trajectory", str(EXAMPLES / "gentle_carry.json"),
                 "--robot", str(gen3_file)]) == 2
    err = capsys.readouterr().err.strip().splitlines()  # (a warning first: no Gen3 meshes)
    assert err[-1].startswith("sloshless check-trajectory: error: ") and \
        "unknown joints ['j2n6s300_joint_1'" in err[-1]
    assert main(["check-trajectory", str(path)]) == 2  # the default robot has no such joints
    assert "joint_names: unknown joints" in capsys.readouterr().err
