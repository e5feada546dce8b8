"""The headless runner and ``sloshless sim run``, end to end with the baseline."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from sloshless.app.cli import main
from sloshless.sims.runner import RunResult, RunTrace, run_scenario
from sloshless.sims.scenario import parse_scenario

SHORT = """\
name: short-hop
robot: {base: {x: 0.0, y: 0.0, yaw: 0.0}, arm: home}
cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
controller: baseline
goals:
  - {position: [1.0, -0.14, 0.78], yaw: 0.0, timeout: 10.0}
duration: 12.0
"""

#: What the issue asks the JSON to carry.
REQUIRED_KEYS = {
    "scenario", "controller", "goals", "all_reached", "spilled", "min_spill_margin",
    "max_slosh_deg", "max_cup_slip_m", "max_cup_tilt_deg", "cup_fell", "max_ee_speed_mps",
    "max_ee_acc_mps2", "sim_time_s", "wall_time_s", "realtime_factor", "solve_ms_p50",
    "solve_ms_p99", "objects",
}
GOAL_KEYS = {"reached", "time_s", "pos_err_m", "yaw_err_deg"}


@pytest.mark.slow
def test_sim_run_json_and_plot_end_to_end(tmp_path, capsys) -> None:
    scenario = tmp_path / "short-hop.yaml"
    scenario.write_text(SHORT)
    png = tmp_path / "run.png"
    rc = main(["sim", "run", str(scenario), "--json", "--controller", "baseline",
               "--plot", str(png), "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0
    data = json.loads(out)  # stdout is exactly one JSON object
    assert REQUIRED_KEYS <= data.keys()
    assert data["scenario"] == "short-hop" and data["controller"] == "baseline"
    assert len(data["goals"]) == 1 and GOAL_KEYS <= data["goals"][0].keys()
    goal = data["goals"][0]
    assert goal["reached"] and data["all_reached"]
    assert goal["pos_err_m"] < 0.01 and goal["yaw_err_deg"] < 2.0
    assert 0.0 < goal["time_s"] < 10.0
    assert not data["spilled"] and not data["cup_fell"]
    assert 0.0 < data["min_spill_margin"] < 1.0 and data["max_slosh_deg"] > 0.5
    assert 0.3 < data["max_ee_speed_mps"] <= 1.05  # the baseline's 1 m/s tray limit
    assert data["sim_time_s"] == pytest.approx(goal["time_s"] + 1.0, abs=0.02)  # + hold
    assert data["realtime_factor"] > 0 and data["solve_ms_p99"] >= data["solve_ms_p50"] > 0
    RunResult.model_validate(data)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_bad_scenario_file_exits_2_with_one_line_and_no_traceback(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT.replace("duration: 12.0", "duration: 12.0\nspeed: ludicrous"))
    proc = subprocess.run(
        [sys.executable, "-m", "sloshless.app.cli", "sim", "run", str(bad), "--json"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and "pybullet build" not in ln]
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert "speed: unknown field" in lines[0] and lines[0].startswith("sloshless sim run: error:")


def test_a_cup_off_the_tray_and_a_bad_config_are_named(tmp_path, capsys) -> None:
    wide = tmp_path / "wide.yaml"
    wide.write_text(SHORT.replace("radius: 0.035", "radius: 0.15"))  # wider than the tray
    assert main(["sim", "run", str(wide), "--json", "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith(f"sloshless sim run: error: {wide}: cup: off the tray")
    bad = tmp_path / "bad-config.yaml"
    bad.write_text(SHORT + "controller_config: {max_tray_speed: -1}\n")
    assert main(["sim", "run", str(bad), "--json", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == "sloshless sim run: error: controller 'baseline': max_tray_speed: Input " \
        "should be greater than 0\n", err  # one line, naming the field
    nmpc = tmp_path / "bad-nmpc.yaml"
    nmpc.write_text(SHORT.replace("controller: baseline", "controller: nmpc")
                    + "controller_config: {horizon_steps: 20}\n")
    assert main(["sim", "run", str(nmpc), "--json", "--no-progress"]) == 2
    assert capsys.readouterr().err == \
        "sloshless sim run: error: controller 'nmpc': horizon_steps: unknown field\n"


def test_json_is_strict_when_the_wall_rise_is_infinite(tmp_path, monkeypatch, capsys) -> None:
    """A spill past vertical leaves an infinite wall rise: printed as null, not Infinity."""
    import sloshless.sims.runner as runner

    real = runner.run_scenario

    def spilled_past_vertical(*args, **kwargs):
        return real(*args, **kwargs).model_copy(update={"max_wall_rise_m": float("inf")})

    monkeypatch.setattr(runner, "run_scenario", spilled_past_vertical)
    scenario = tmp_path / "short.yaml"
    scenario.write_text(SHORT.replace("duration: 12.0", "duration: 0.2"))
    assert main(["sim", "run", str(scenario), "--json", "--no-progress"]) == 0

    def refuse(name: str):
        raise AssertionError(f"non-standard JSON constant {name}")

    data = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert data["max_wall_rise_m"] is None and data["sim_time_s"] == pytest.approx(0.2)


def test_missing_file_exits_2(capsys) -> None:
    assert main(["sim", "run", "/nonexistent/scenario.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_an_abandoned_goal_is_reported_and_the_next_one_given() -> None:
    text = SHORT.replace(
        "  - {position: [1.0, -0.14, 0.78], yaw: 0.0, timeout: 10.0}\n",
        "  - {position: [0.5535, -0.1376, 0.90], yaw: 0.0, timeout: 0.3}\n"
        "  - {position: [0.5535, -0.1376, 0.90], yaw: 0.0, timeout: 5.0}\n",
    ).replace("duration: 12.0", "duration: 6.0")
    trace = RunTrace()
    result = run_scenario(parse_scenario(yaml.safe_load(text)), trace=trace)
    first, second = result.goals
    assert not first.reached and first.time_s == pytest.approx(0.3, abs=0.011)
    assert first.pos_err_m > 0.01
    assert second.reached and second.pos_err_m < 0.01
    assert not result.all_reached and result.stop_reason == "goals done"
    assert len(trace.t) == result.control_steps + 1 and trace.reached_t
    assert not result.is_mpc


def test_leaving_the_arena_stops_the_run() -> None:
    data = yaml.safe_load(SHORT)
    data["arena"] = {"x": [-1.0, 0.2], "y": [-1.0, 1.0]}
    result = run_scenario(parse_scenario(data))
    assert result.stop_reason == "left arena" and not result.all_reached
    assert result.goals[0].time_s is not None and not result.goals[0].reached


def test_shipped_scenarios_dir_is_packaged() -> None:
    import sloshless.sims.scenario as sc

    assert Path(sc.scenarios_dir()).is_dir() and len(sc.shipped_scenarios()) >= 8


class _Hold:
    """Commands rest; the tray stays where it starts (a goal there is reached but for its yaw)."""

    name = "hold"

    def __init__(self, controls_yaw: bool) -> None:
        from sloshless.controller.interface import ControllerInfo

        self.controls_yaw = controls_yaw
        self._info = ControllerInfo(status="ok")

    def set_goal(self, goal, state) -> None:
        pass

    def step(self, state):
        import numpy as np

        from sloshless.controller.interface import Command

        return Command(0.0, 0.0, np.zeros(6))

    @property
    def info(self):
        return self._info


@pytest.mark.parametrize("controls_yaw", [True, False])
def test_yaw_is_judged_only_for_controllers_that_control_it(controls_yaw: bool) -> None:
    from sloshless.controller.kinematics import TRAY_FRAME, default_model
    from sloshless.controller.kinova_j2n6s300 import HOME_Q

    p, _ = default_model().frame_pose([0.0, 0.0, 0.0], HOME_Q, TRAY_FRAME)
    text = SHORT.replace("[1.0, -0.14, 0.78], yaw: 0.0, timeout: 10.0",
                         f"[{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}], yaw: 0.5, timeout: 1.0")
    text = text.replace("duration: 12.0", "duration: 2.0")
    result = run_scenario(parse_scenario(yaml.safe_load(text)), controller=_Hold(controls_yaw))
    (goal,) = result.goals
    assert goal.pos_err_m < 1e-3 and goal.yaw_err_deg > 20.0  # the yaw error is reported
    assert goal.reached is (not controls_yaw)


@pytest.mark.slow
def test_two_goal_reaches_both_goals_with_the_tray_level() -> None:
    """Issue 11: the second goal once stalled 17 mm short, then (undamped RTI steps after the
    new goal) diverged and dropped the cup."""
    from sloshless.sims.scenario import load_scenario, scenarios_dir

    result = run_scenario(load_scenario(scenarios_dir() / "two-goal.yaml"))
    assert result.all_reached and result.stop_reason == "goals done", result.goals
    assert not result.spilled and not result.cup_fell and result.max_cup_slip_m < 0.005
    assert all(g.tilt_deg < 2.0 for g in result.goals)
    assert result.stalls == 0


@pytest.mark.slow
def test_a_stall_is_detected_and_the_goal_replanned() -> None:
    """The NMPC loses its goal mid-way (a fault): it brakes and holds; the supervisor notices
    no progress, re-plans, and the goal is reached."""
    data = yaml.safe_load(SHORT)
    data["controller"] = "nmpc"
    data["duration"] = 10.0
    lost = {}

    def lose_goal(obs, controller, twin) -> None:
        if obs.t >= 0.5 and not lost:
            lost["t"] = obs.t
            controller.set_goal(None, twin.state())

    from sloshless.sims.loop import ReachCriteria

    result = run_scenario(parse_scenario(data), hooks=[lose_goal],
                          criteria=ReachCriteria(stall_s=1.0))
    (goal,) = result.goals
    assert lost and goal.reached and goal.stalls == 1 and result.stalls == 1
    assert goal.time_s > 1.5  # the hold lasted the stall window before the re-plan
    assert not result.spilled


class _BrokenAfter:
    """The baseline, whose commands turn to NaN from ``t_s`` on (a broken controller)."""

    controls_yaw = True

    def __init__(self, inner, t_s: float) -> None:
        self.inner, self.t_s = inner, t_s
        self.name = inner.name

    def set_goal(self, goal, state) -> None:
        self.inner.set_goal(goal, state)

    def step(self, state):
        cmd = self.inner.step(state)
        if state.t >= self.t_s:
            return type(cmd)(float("nan"), cmd.omega, cmd.dq)
        return cmd

    @property
    def info(self):
        return self.inner.info


def test_a_broken_command_fails_the_goal_and_brakes_as_in_the_service() -> None:
    """The loop's one behaviour on a broken command (``ClosedLoop``; the service's runtime test
    ``test_controller_failures_fail_the_goal[nan]`` sees the same): the goal fails, the robot
    brakes to rest, nothing broken reaches the twin."""
    from sloshless.controller.kinematics import default_model
    from sloshless.sims.loop import Scene, build_controller

    data = yaml.safe_load(SHORT)
    data["controller"] = "baseline"
    data["duration"] = 6.0
    sc = parse_scenario(data)
    robot = default_model()
    inner = build_controller("baseline", robot, Scene.from_scenario(sc))
    seen: list[float] = []
    result = run_scenario(sc, robot=robot, controller=_BrokenAfter(inner, 0.5),
                          hooks=[lambda obs, c, twin: seen.append(twin.state().base_twist[0])])
    (goal,) = result.goals
    assert not goal.reached and result.controller_fallbacks >= 1
    assert result.stop_reason == "goals done"  # the failed goal ended the run, at rest
    assert np.all(np.isfinite(seen)) and abs(seen[-1]) < 0.01
