"""The runner reports obstacle contacts and clearances (``sim run --json``)."""

from __future__ import annotations

import json

import pytest

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.sims.runner import result_json, run_scenario
from sloshless.sims.scenario import parse_scenario

SCENARIO = {
    "name": "blocked", "controller": "baseline", "duration": 8.0,
    "cup": {"radius": 0.035, "height": 0.10, "fill_height": 0.07, "mass": 0.05, "friction": 0.5},
    "goals": [{"position": [3.2, 0.0, 0.75], "timeout": 7.0}],
    "obstacles": [
        {"name": "pillar", "shape": "cylinder", "radius": 0.15, "height": 2.0,
         "position": [1.6, 0.0, 0.0]},
        {"name": "aside", "shape": "box", "size": [0.3, 0.3, 1.0], "position": [1.6, 2.0, 0.0]},
    ],
}


def test_the_baseline_drives_into_a_pillar_and_the_run_says_so():
    r = run_scenario(parse_scenario(SCENARIO))
    data = json.loads(result_json(r))
    assert data["collisions"] >= 1
    by = {o["name"]: o for o in data["obstacles"]}
    assert by["pillar"]["collided"] and by["pillar"]["min_clearance_m"] <= 0.0
    assert not by["aside"]["collided"] and by["aside"]["min_clearance_m"] > 1.0
    assert data["min_clearance_m"] == by["pillar"]["min_clearance_m"]


def test_without_obstacles_there_is_nothing_to_report():
    r = run_scenario(parse_scenario({**SCENARIO, "obstacles": [], "duration": 0.5}))
    assert r.collisions == 0 and r.min_clearance_m is None and r.obstacles == []


PILLAR = {"name": "pillar", "shape": "cylinder", "radius": 0.15, "height": 2.0,
          "position": [1.6, 0.0, 0.0]}


def _appearing_pillar(t_appear: float):
    """A hook that puts the pillar in the twin's world at ``t_appear`` (s), mid-goal."""
    from sloshless.controller.obstacles import parse_obstacles

    def hook(obs, ctrl, twin) -> None:
        if obs.t >= t_appear and not twin.obstacles:
            twin.set_obstacles(parse_obstacles([PILLAR]))

    return hook


@pytest.mark.slow
def test_a_static_obstacle_appearing_on_the_path_is_planned_round():
    """The pillar appears 0.35 s into the carry (the base at 0.77 m/s, the tray 0.9 m from it),
    on the straight line ahead: the controller sees it, the base path is re-planned round it
    (once) and the robot goes round it with more than the MPC's own margin, 0.08 m (0.17 m).
    Before, the runner never told the controller; left to the MPC alone, as the service did, the
    robot scraped past at the margin. The quicker transport of issue 11's second round is at
    1.22 m/s 0.5 s in, where this test first put the pillar, and hits it there; appearing later
    (faster, nearer) the earlier controller hit it too (README, "Closing the gap, second
    round")."""
    scenario = parse_scenario({**SCENARIO, "controller": "nmpc", "obstacles": [],
                               "duration": 12.0,
                               "goals": [{"position": [3.2, 0.0, 0.75], "timeout": 11.0}]})
    r = run_scenario(scenario, hooks=[_appearing_pillar(0.35)])
    assert r.replans == 1
    assert r.all_reached and not r.spilled and r.collisions == 0
    margin = NmpcConfig().obstacles.margin_m
    assert r.obstacles[0].name == "pillar" and r.min_clearance_m > margin + 0.005
