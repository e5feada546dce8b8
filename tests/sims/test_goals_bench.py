"""bench goals: seeded random goals from random starts in the 6 x 6 m arena."""

from __future__ import annotations

import math

import numpy as np

from sloshless.app.cli import main
from sloshless.sims.goals_bench import HALF_SIDE, MIN_DISTANCE, Z_RANGE, random_scenarios


def test_random_goals_are_seeded_and_inside_the_arena() -> None:
    a, b = random_scenarios(20, seed=3), random_scenarios(20, seed=3)
    assert [s.model_dump() for s in a] == [s.model_dump() for s in b]
    assert [s.model_dump() for s in a] != [s.model_dump() for s in random_scenarios(20, 4)]
    for s in a:
        (g,) = s.goals
        base = s.robot.base
        assert abs(base.x) <= HALF_SIDE and abs(base.y) <= HALF_SIDE
        assert abs(g.position[0]) <= HALF_SIDE and abs(g.position[1]) <= HALF_SIDE
        assert Z_RANGE[0] <= g.position[2] <= Z_RANGE[1]
        assert math.hypot(g.position[0] - base.x, g.position[1] - base.y) >= MIN_DISTANCE


def test_bench_goals_needs_a_goal(capsys) -> None:
    assert main(["bench", "goals", "--n", "0"]) == 2
    err = capsys.readouterr().err
    assert "--n" in err and "Traceback" not in err


def test_a_fixed_bases_goals_lie_within_its_arms_reach() -> None:
    """An arm on a table stays at the origin; its goals lie within its reach bound of the
    shoulder, away from the vertical through it."""
    from tests.robots import shipped_robot

    robot = shipped_robot("table-ur5e")
    shoulder, reach = robot.arm_reach()
    for sc in random_scenarios(30, seed=1, robot=robot):
        assert sc.robot.base.model_dump() == {"x": 0.0, "y": 0.0, "yaw": 0.0}
        p = np.array(sc.goals[0].position)
        assert np.linalg.norm(p - shoulder) <= 0.8 * reach
        assert np.linalg.norm(p[:2] - shoulder[:2]) >= 0.25 * reach
