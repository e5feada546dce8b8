"""Carry a cup past a pillar standing in the way, with the NMPC and with the baseline.

An obstacle (:class:`controller.obstacles.Obstacle`) is a sphere, an upright cylinder or a box,
static, walking at a constant velocity or thrown; positions in the world frame, m (a cylinder's
``position`` is the centre of its base). The scene here is built in code; it is the shipped
``sims/scenarios/pillar.yaml``: a pillar of radius 0.15 m on the straight line to a goal 3.2 m
ahead. The NMPC's base path goes around it and its constraints keep the base, the arm, the tray
and the cup clear of it; the baseline (which knows nothing of obstacles) drives into it.

Run from the repository root::

    .venv/bin/python examples/03_obstacle_scene.py                        # NMPC, then baseline
    .venv/bin/python examples/03_obstacle_scene.py --controllers nmpc

The NMPC's code for this scene is compiled once (about a minute) and cached.
"""

from __future__ import annotations

import argparse

from sloshless.controller.cup import CupConfig
from sloshless.controller.obstacles import Obstacle
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import GoalSpec, Scenario


def pillar_scene() -> Scenario:
    """The default cup carried 3.2 m ahead, a pillar half way (world frame, m)."""
    pillar = Obstacle(name="pillar", shape="cylinder", radius=0.15, height=2.0,
                      position=(1.6, 0.0, 0.0))
    return Scenario(
        name="pillar", cup=CupConfig(radius=0.035, height=0.10, fill_height=0.07, mass=0.05,
                                     friction=0.5),
        obstacles=(pillar,), duration=30.0,
        goals=[GoalSpec(position=(3.2, 0.0, 0.75), yaw=0.0, timeout=25.0)],
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controllers", default="nmpc,baseline",
                        help="comma-separated: nmpc, baseline")
    args = parser.parse_args()

    scenario = pillar_scene()
    for ob in scenario.obstacles:
        print(f"obstacle {ob.name}: {ob.shape} r {ob.radius} m at {ob.position} m")
    for name in args.controllers.split(","):
        result = run_scenario(scenario, name.strip())
        goal = result.goals[0]
        clearance = {o.name: o.min_clearance_m for o in result.obstacles}
        print(f"{result.controller:>8}: reached {goal.reached}"
              + (f" in {goal.time_s:.2f} s" if goal.reached else "")
              + f", stop: {result.stop_reason}, collisions {result.collisions}, "
              f"min clearance {clearance['pillar']:+.3f} m, spilled {result.spilled}")


if __name__ == "__main__":
    main()
