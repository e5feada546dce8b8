"""The runner reports obstacle contacts and clearances (``sim run --json``)."""

from __future__ import annotations

import json

from sims.runner import result_json, run_scenario
from sims.scenario import parse_scenario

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
