"""The shipped obstacle scenarios with the NMPC: reached, no collision, water in, nothing slid
more than 5 mm or tipped (the issue's "done when")."""

from __future__ import annotations

import pytest

from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir

pytestmark = pytest.mark.slow


# pillar runs through the service (tests/app/test_api_obstacles.py) and in bench obstacles
@pytest.mark.parametrize("name", ["crossing", "thrown-ball"])
def test_the_nmpc_carries_the_cup_past_the_obstacles(name):
    sc = load_scenario(scenarios_dir() / f"{name}.yaml")
    r = run_scenario(sc, "nmpc")
    assert r.all_reached, r.goals
    assert r.collisions == 0 and r.min_clearance_m > 0.0
    assert not any(o.collided for o in r.obstacles)
    assert not r.spilled and not r.cup_fell
    assert r.max_cup_slip_m <= 0.005 and r.max_cup_tilt_deg < 1.0


def test_the_baseline_is_hit_by_the_ball():
    """The throw is a real one: the level-tray baseline, which ignores obstacles, is hit."""
    r = run_scenario(load_scenario(scenarios_dir() / "thrown-ball.yaml"), "baseline")
    assert r.collisions >= 1 and r.obstacles[0].collided
