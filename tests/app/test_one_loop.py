"""One loop: the same scenario through the headless runner and through ``sloshless serve`` on the
twin gives the same outcome (the low-friction bug: the service once planned with the cup's mu 0.5
on a mu 0.15 tray and slid the cup 0.118 m where the runner slid it 0.79 mm)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sloshless.app.settings import Settings
from sloshless.sims import record_messages as topics
from sloshless.sims.recording import read_messages
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir
from tests.app.helpers import serve_process, serve_running

pytestmark = pytest.mark.slow

GOAL = [2.0, 0.3, 0.8]  # low-friction's goal, as the issue sent it to the service


@pytest.fixture(scope="module")
def runner_result():
    return run_scenario(load_scenario(scenarios_dir() / "low-friction.yaml"))


def _serve_goal() -> tuple[dict, float, float]:
    """``(goal record, largest cup slip seen, final slip)`` of the goal sent to a real service."""
    # the service's own settings are its defaults; the NMPC code cache is the runner's (compiled
    # once by the runner fixture, so the service's first goal does not wait for gcc)
    # (and its records go to the test's data directory, never the user's)
    with serve_process("--scenario", "low-friction") as http:
        r = http.post("/api/goals", json={"position": GOAL, "yaw": 0.0, "timeout_s": 25.0})
        assert r.status_code == 201, r.text
        gid = r.json()["id"]
        max_slip = 0.0
        deadline = time.monotonic() + 300.0  # the goal waits, pending, while the NMPC builds
        while True:
            frame = http.get("/api/state").json()
            max_slip = max(max_slip, frame["objects"][0]["slip_m"] or 0.0)
            rec = http.get(f"/api/goals/{gid}").json()
            if rec["status"] not in ("pending", "active"):
                break
            assert time.monotonic() < deadline, f"goal still {rec['status']}"
            time.sleep(0.05)
        time.sleep(0.5)  # the hold after arrival, as the runner watches it
        final = http.get("/api/state").json()["objects"][0]["slip_m"]
        return rec, max(max_slip, final), final


def test_runner_and_service_agree_on_low_friction(runner_result) -> None:
    assert tuple(runner_result.goals[0].position) == tuple(GOAL)
    rec, max_slip, final_slip = _serve_goal()
    assert runner_result.all_reached and rec["status"] == "reached", rec
    assert runner_result.max_cup_slip_m < 0.005 and max_slip < 0.005
    assert abs(max_slip - runner_result.max_cup_slip_m) < 0.001
    assert final_slip < 0.005


# ------------------------------------------------------------ the same ticks, command by command
#: (scenario, what it adds): a payload, a static obstacle, an operator's e-stop mid-transport.
TICK_CASES = [("two-cups", {}), ("pillar", {}), ("straight-2m", {"estop_at": 1.0})]


def _played(tmp_path: Path, name: str, extra: dict) -> Path:
    """The shipped scenario ``name`` with ``extra``, the NMPC's wall-clock solve budget off (a
    budget makes the commands depend on the machine's load, not on the loop), and one control
    period of command latency (what the service's twin, stepping in its own process while the
    loop computes, has: ``settings.twin_process``), as a file."""
    data = yaml.safe_load((scenarios_dir() / f"{name}.yaml").read_text())
    cfg = data.get("controller_config") or {}
    cfg["solver"] = {**cfg.get("solver", {}), "time_budget_ms": None}
    twin = data.get("twin") or {}
    period = 1.0 / float(twin.get("control_hz", 100.0))
    twin["realism"] = {**(twin.get("realism") or {}), "command_latency_s": period}
    data.update(extra, controller_config=cfg, twin=twin, name=f"{name}-ticks")
    path = tmp_path / f"{name}-ticks.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class _Commands:
    """Runner hook: every command the loop gave, by tick time."""

    def __init__(self) -> None:
        self.by_t: dict[float, tuple[float, ...]] = {}

    def __call__(self, obs, controller, twin) -> None:
        pass

    def after_step(self, obs, cmd, info) -> None:
        self.by_t[round(obs.t, 6)] = (cmd.v, cmd.omega, *map(float, cmd.dq))


def _service_commands(path: Path, data_dir: Path, until_t: float) -> dict[float, tuple]:
    """Every command a real ``sloshless serve --play`` sent until robot time ``until_t`` (s) at
    least, from its MCAP recording."""
    # goals planned on the loop's thread as they start, as the runner plans them (planned in a
    # process beside the loop, a goal starts a few ticks later, whenever its plan comes back)
    with serve_running("--scenario", str(path), "--play",
                       env={"SLOSHLESS_GOAL_PLANNING": "loop"}) as (_, http, _port):
        deadline = time.monotonic() + 180.0
        while http.get("/api/state").json().get("t", -1.0) <= until_t + 0.05:
            assert time.monotonic() < deadline, "the service's loop did not get there"
            time.sleep(0.1)
    (mcap,) = sorted((data_dir / "recordings").glob("*.mcap"))
    out = {}
    for m in read_messages(mcap, [topics.COMMANDS]):
        msg = m.data
        out[round(msg["t"], 6)] = (msg["v"], msg["omega"], *msg["dq"])
    return out


@pytest.mark.parametrize("name, extra", TICK_CASES, ids=[c[0] for c in TICK_CASES])
def test_runner_and_service_give_the_same_command_every_tick(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, extra: dict) -> None:
    path = _played(tmp_path, name, extra)
    hook = _Commands()
    result = run_scenario(load_scenario(path), hooks=[hook], brake=Settings().brake)
    assert result.control_steps > 100 and len(hook.by_t) == result.control_steps
    if "estop_at" in extra:
        assert not result.all_reached and result.goals[0].time_s is not None
    else:
        assert result.all_reached
    data_dir = tmp_path / "service-data"
    monkeypatch.setenv("SLOSHLESS_DATA_DIR", str(data_dir))
    served = _service_commands(path, data_dir, until_t=max(hook.by_t))
    missing = sorted(set(hook.by_t) - set(served))
    assert not missing, f"{len(missing)} runner ticks the service did not send, from {missing[0]}"
    worst = max(hook.by_t, key=lambda t: float(np.max(np.abs(
        np.subtract(hook.by_t[t], served[t])))))
    diff = float(np.max(np.abs(np.subtract(hook.by_t[worst], served[worst]))))
    assert diff == 0.0, f"t = {worst} s: runner {hook.by_t[worst]} != service {served[worst]}"
