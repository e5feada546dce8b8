"""E-stops on the twin (sims.estop_bench): the stop ends at rest on a slippery tray too."""

from __future__ import annotations

import pytest

from sloshless.sims.estop_bench import inject_estop
from sloshless.sims.scenario import load_scenario, scenarios_dir

pytestmark = pytest.mark.slow


def test_an_estop_on_a_slippery_tray_comes_to_rest() -> None:
    """low-friction (the tray's friction 0.3 of the cup's 0.5), e-stop 1 s in at 1.8 m/s: the
    stopping MPC once kept the arm creeping at 0.05-0.09 rad/s after the base had stopped and
    the robot never came to rest; the landing now takes over once the base is at rest, and the
    robot is at rest within the 2 s watched (1.53 s from 1.81 m/s; 1.36 s from 1.78 m/s with the
    transport before issue 11's fourth round)."""
    sc = load_scenario(scenarios_dir() / "low-friction.yaml")
    r = inject_estop(sc, 1.0, watch_s=2.0, optimal=False)
    assert r.speed_mps > 1.2
    assert r.stop_time_s is not None and r.stop_time_s < 2.0
    assert not r.spilled and r.max_cup_slip_m < 0.01
    assert r.stop_mpc_ticks > 10  # the stopping MPC did the braking, the landing the rest
