"""The command line on fuzzed files, in-process (``app.cli.main``): every file gets exit 0 or 1
with the command's output, or exit 2 with one error line on stderr; never a traceback."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import yaml
from hypothesis import given
from hypothesis import strategies as st

from sloshless.app.cli import main
from tests.fuzz.strategies import FUZZ, mutated, mutated_text
from tests.fuzz.test_robot_config_fuzz import BASE as ROBOT
from tests.fuzz.test_robot_config_fuzz import TEXT as ROBOT_TEXT
from tests.fuzz.test_scenario_fuzz import BASES as SCENARIOS
from tests.fuzz.test_trajectory_fuzz import BASES as TRAJECTORIES
from tests.fuzz.test_trajectory_fuzz import violent


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _one_error_line(command: str, out: str, err: str) -> str:
    lines = err.splitlines()
    assert out == "" and len(lines) == 1, err
    assert lines[0].startswith(f"sloshless {command}: error: ") and "Traceback" not in err
    return lines[0]


trajectory_files = st.one_of(
    st.sampled_from(TRAJECTORIES).flatmap(lambda b: mutated(b, max_mutations=3)).map(json.dumps),
    st.sampled_from(TRAJECTORIES).map(json.dumps).flatmap(mutated_text),
    violent().map(json.dumps))


@FUZZ
@given(trajectory_files)
def test_check_trajectory_exits_0_1_or_2_with_one_line(scratch: Path, text: str) -> None:
    path = scratch / "trajectory.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    rc, out, err = _run(["check-trajectory", str(path), "--rate", "50", "--settle", "0.5"])
    assert rc in (0, 1, 2)
    if rc == 2:
        assert str(path) in _one_error_line("check-trajectory", out, err)
    else:
        verdict = json.loads(out)
        assert err == "" and verdict["spills"] is (rc == 1)


@FUZZ
@given(mutated(ROBOT, max_mutations=3).map(yaml.safe_dump) | mutated_text(ROBOT_TEXT))
def test_urdf_of_a_robot_file_exits_0_or_2_with_one_line(scratch: Path, text: str) -> None:
    path = scratch / "robot.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    rc, out, err = _run(["urdf", "--config", str(path)])
    if rc == 0:
        assert out.startswith("<?xml") and err == ""
    else:
        assert rc == 2 and str(path) in _one_error_line("urdf", out, err)


#: Scenarios without their goals: never valid (so nothing runs a simulation), broken further.
GOALLESS = [{k: v for k, v in s.items() if k != "goals"} for s in SCENARIOS.values()]


@FUZZ
@given(st.sampled_from(GOALLESS).flatmap(lambda b: mutated(b, max_mutations=3)).map(
    lambda d: yaml.safe_dump(d, allow_unicode=True)).flatmap(
    lambda t: st.just(t) | mutated_text(t)))
def test_sim_run_of_a_bad_scenario_exits_2_with_one_line(scratch: Path, text: str) -> None:
    path = scratch / "scenario.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    rc, out, err = _run(["sim", "run", str(path), "--no-progress"])
    assert rc == 2 and str(path) in _one_error_line("sim run", out, err)
