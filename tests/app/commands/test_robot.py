"""``sloshless robot check``: what it prints for the shipped robots, one line and exit 2 on a bad
file; the ``--robot FILE`` / ``SLOSHLESS_ROBOT`` helper."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sloshless.app.cli import main
from sloshless.app.commands._args import ROBOT_ENV, add_robot_option, robot_file
from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.robot_description import DEFAULT_ROBOT_FILE, ROBOTS_DIR


def _json(capsys, *argv: str) -> tuple[dict, str]:
    assert main(["robot", "check", *argv, "--json"]) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


def test_the_default_robot(capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ROBOT_ENV, raising=False)
    assert main(["robot", "check"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    out = captured.out
    assert out.startswith("robot jackal-j2n6s300\nbase: diff_drive, footprint 0.508 x 0.430 m")
    for name in kin.ARM_JOINTS:
        assert name in out
    assert "  j2n6s300_joint_2  revolute      0.8203    5.4629   0.6283" in out
    assert "spheres: 5\n" in out  # the chassis's two and the three its file lists
    assert "tray at home: [0.5535, -0.1376, 0.7956] m in base_link" in out
    assert "tilt 0.0000 deg" in out
    assert "tray reach: [0.10" in out and "m in base_link (level, ahead of the arm's root" in out


def test_seven_dof_json_with_the_mesh_warning(capsys) -> None:
    body, err = _json(capsys, str(ROBOTS_DIR / "jackal-gen3.yaml"))
    assert body["name"] == "jackal-gen3" and body["arm"]["n_joints"] == 7
    assert body["file"] == str(ROBOTS_DIR / "jackal-gen3.yaml")
    assert [j["name"] for j in body["arm"]["joints"]] == [f"Actuator{i}" for i in range(1, 8)]
    assert body["arm"]["joints"][0] == {
        "name": "Actuator1", "type": "continuous", "continuous": True, "lower": None,
        "upper": None, "velocity": 0.8727, "acceleration": 3.0, "jerk": 30.0, "home": 0.0}
    assert err.count("\n") == 1 and err.startswith("sloshless robot: warning: ")
    assert "mesh file(s) not found" in err and len(body["warnings"]) == 1


def test_omni_and_fixed_bases(capsys) -> None:
    omni, _ = _json(capsys, str(ROBOTS_DIR / "ridgeback-ur5e.yaml"))
    assert omni["base"]["kind"] == "omni" and omni["base"]["limits"]["speed"]["linear"] == 1.0
    fixed, _ = _json(capsys, str(ROBOTS_DIR / "table-ur5e.yaml"))
    assert fixed["base"] == {"kind": "fixed", "footprint": None, "height": 0.0, "limits": None}
    assert fixed["spheres"] < omni["spheres"]  # no base body
    # the arm on its table carries the tray down near the table top; on the base, above its top
    assert fixed["tray"]["reach"]["lower_m"][2] < 0.1 < omni["base"]["height"] < omni["tray"][
        "reach"]["lower_m"][2]


def test_a_bad_file_is_one_line_and_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "robot.yaml"
    text = DEFAULT_ROBOT_FILE.read_text().replace("urdf: j2n6s300/j2n6s300.urdf",
                                                  f"urdf: {ROBOTS_DIR}/j2n6s300/j2n6s300.urdf")
    bad.write_text(text.replace("home: [4.8046852, 2.92482,", "home: [4.8046852, 0.1,"))
    run = subprocess.run([sys.executable, "-m", "sloshless.app.cli", "robot", "check", str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr == (f"sloshless robot: error: {bad}: arm.home.1: 0.1 rad is outside the "
                          "limits of joint 'j2n6s300_joint_2', [0.8203, 5.463] rad\n")


def test_the_environment_names_the_file(capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ROBOT_ENV, str(ROBOTS_DIR / "table-ur5e.yaml"))
    body, _ = _json(capsys)
    assert body["name"] == "table-ur5e"


def test_robot_option_helper(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    parser = argparse.ArgumentParser()
    add_robot_option(parser)
    monkeypatch.delenv(ROBOT_ENV, raising=False)
    assert robot_file(parser.parse_args([]).robot) == DEFAULT_ROBOT_FILE
    gen3 = str(ROBOTS_DIR / "jackal-gen3.yaml")
    assert robot_file(parser.parse_args(["--robot", gen3]).robot) == Path(gen3)
    monkeypatch.setenv(ROBOT_ENV, "  ")
    assert robot_file(None) == DEFAULT_ROBOT_FILE  # set but empty: the default
    monkeypatch.setenv(ROBOT_ENV, str(ROBOTS_DIR / "table-ur5e.yaml"))
    assert robot_file(None) == ROBOTS_DIR / "table-ur5e.yaml"
    assert robot_file(gen3) == Path(gen3)  # --robot wins over the environment
    with pytest.raises(ValueError, match=r"^--robot: no robot description file at '/nowhere"):
        robot_file("/nowhere.yaml")
    monkeypatch.setenv(ROBOT_ENV, str(tmp_path / "gone.yaml"))
    with pytest.raises(ValueError, match=rf"^{ROBOT_ENV}: no robot description file at"):
        robot_file(None)
