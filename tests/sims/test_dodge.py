"""Whether a thrown ball could be dodged at all (:mod:`sims.dodge`): from the NMPC's state at
the launch, a ball from 0.8 m away with 0.3 s of warning aimed at the tray is never called
dodgeable (the best the whole robot can do, water and contacts kept, still touches it, or
IPOPT does not settle), one passing a metre wide of the robot is."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.kinematics import default_model
from sloshless.sims.dodge import CLEARANCE_SOUGHT_M, LaunchState, dodge_possible
from sloshless.sims.mpc_bench import nmpc_for
from sloshless.sims.runner import RunTrace, run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir
from sloshless.sims.throws import aim_throw

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def carried():
    """The thrown-ball scenario carried without its ball: the tray's path, for aiming."""
    robot = default_model()
    base = load_scenario(scenarios_dir() / "thrown-ball.yaml")
    sc = base.model_copy(update={"obstacles": ()})
    trace = RunTrace()
    run_scenario(sc, "nmpc", robot=robot, controller=nmpc_for(sc, robot), trace=trace)
    return robot, base, np.asarray(trace.t), np.asarray(trace.p_tray)


def _check(carried, offset_y: float, warning_s: float, max_iter: int):
    robot, base, t, p = carried
    t_hit = 1.2
    aim = np.array([np.interp(t_hit, t, p[:, k]) for k in range(3)]) + [0.0, offset_y, 0.05]
    h0 = 1.0  # thrown from a hand 1 m up, 2.6 m/s across the path
    vz = (aim[2] - h0 + 0.5 * 9.81 * warning_s**2) / warning_s
    ball = aim_throw(aim, t_hit, (0.0, 2.6, vz), flight_s=warning_s)
    sc = base.model_copy(update={"obstacles": (ball,)})
    ctrl = nmpc_for(sc, robot)
    launch = LaunchState(ball.launch_t)
    run_scenario(sc, "nmpc", robot=robot, controller=ctrl, hooks=[launch])
    assert launch.x0 is not None and launch.x0.shape == (ctrl.model.nx,)
    return dodge_possible(ctrl, launch.x0, ball, t_hit, max_iter=max_iter)


def test_a_ball_at_the_tray_with_a_third_of_a_second_is_not_called_dodgeable(carried) -> None:
    """IPOPT either finds the best clearance below 0 or does not settle (what the bench
    reports as unsettled): it never calls this throw dodgeable."""
    check = _check(carried, 0.0, 0.3, max_iter=150)
    assert check.possible is not True, check
    assert check.possible is None or check.clearance_m < 0.0, check
    assert check.nodes * 0.02 >= check.horizon_s - 1e-9  # nodes at most 20 ms apart


def test_a_ball_a_metre_wide_needs_no_dodge(carried) -> None:
    check = _check(carried, 1.0, 0.3, max_iter=150)
    assert check.possible is True and check.clearance_m == pytest.approx(
        CLEARANCE_SOUGHT_M, abs=1e-3), check


def test_a_steep_lob_falling_between_two_nodes_is_dodged() -> None:
    """A lob from 4.3 m beside the path, 3.6 m high at its top, falling 7 m/s onto the tray near
    the goal with 1.4 s of warning (one of `bench obstacles --warning 0.3:1.5`'s throws). It
    falls farther between two 50 ms nodes than a tray and a cup are tall: planned with the ball
    where it is at each node, the tray stepped 4 cm aside and the ball struck it (a dodge was
    possible: `--feasibility`). The NMPC plans with each node's swept ball
    (:meth:`Obstacle.swept_capsules`) and takes it clear."""
    robot = default_model()
    base = load_scenario(scenarios_dir() / "thrown-ball.yaml")
    ball = base.obstacles[0].model_copy(update={
        "position": (2.8423, -4.2707, 1.5119), "velocity": (0.2182, 3.0554, 6.4268),
        "launch_t": 0.5683, "ballistic": True})
    sc = base.model_copy(update={"obstacles": (ball,)})
    r = run_scenario(sc, "nmpc", robot=robot, controller=nmpc_for(sc, robot))
    assert r.all_reached and not r.spilled, r.stop_reason
    assert r.collisions == 0 and r.min_clearance_m > 0.0, r.min_clearance_m
