"""Fuzzed robot description files (controller.robot_config): every file is a robot whose numbers
are all finite (and so is the URDF built from it), or one line naming the file and the field.
(NaN, inf and sizes of 10^300 m or 10^-323 m were taken: the URDF had inf inertias and speeds.)"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import yaml
from hypothesis import example, given
from hypothesis import strategies as st

from sloshless.controller.robot_config import RobotConfig, load_robot_config
from sloshless.controller.urdf_builder import build_urdf
from tests.fuzz.strategies import FUZZ, assert_finite, assert_one_line, mutated, mutated_text

TEXT = resources.files("sloshless.controller.data").joinpath("robot.yaml").read_text()
BASE = yaml.safe_load(TEXT)


def _load(path: Path) -> RobotConfig | None:
    try:
        cfg = load_robot_config(path)
    except ValueError as exc:
        assert assert_one_line(exc).startswith(str(path))
        return None
    assert_finite(cfg, "robot")
    urdf = build_urdf(cfg)
    assert not re.search(r"\b(nan|inf|infinity)\b", urdf, re.IGNORECASE), urdf
    return cfg


@FUZZ
@given(mutated(BASE, max_mutations=4))
@example(data={**BASE, "arm_mount": {"xyz": [0.1, 0.0, 0.29], "yaw": float("nan")}})  # NaN
@example(data={**BASE, "tray": {**BASE["tray"], "xyz": [0.0, float("inf"), 0.15]}})  # inf too
@example(data={**BASE, "base": {**BASE["base"], "chassis_size": [5e299, 0.43, 0.25]}})  # inf
@example(data={**BASE, "base": {**BASE["base"], "wheel_radius": 5e-324}})  # inertia, speed
@example(data={**BASE, "a\nb": 1})  # an unknown key printed as it is broke the line
def test_mutated_robot_files_load_or_get_one_line(scratch: Path, data) -> None:
    path = scratch / "robot.yaml"
    path.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8",
                    errors="surrogatepass")
    _load(path)


@FUZZ
@given(mutated_text(TEXT) | st.text(max_size=200))
def test_mutated_robot_yaml_text_loads_or_gets_one_line(scratch: Path, text: str) -> None:
    path = scratch / "robot.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _load(path)
