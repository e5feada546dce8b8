"""The arm keeps clear of its own payload: the objects as segments, the arm's spheres that move
relative to the tray, and the NMPC's clearance rows (one per object)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import HOME_SLACK_M, PathConstraints
from sloshless.controller.payload import Payload
from sloshless.controller.robot_spheres import (
    payload_clearances,
    payload_cores,
    tray_relative_spheres,
)
from sloshless.sims.scenario import load_scenario, scenarios_dir
from tests.robots import shipped_robot

ROBOTS = ("jackal-j2n6s300", "jackal-gen3", "ridgeback-ur5e", "table-ur5e")


def _robot(name: str):
    return default_model() if name == "jackal-j2n6s300" else shipped_robot(name)


def _payload(name: str) -> Payload:
    if name == "cup":
        return Payload.from_cup(CupConfig())
    return load_scenario(scenarios_dir() / f"{name}.yaml").payload


def _rows(pc: PathConstraints, q: np.ndarray, base_pose=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The payload rows at base pose ``base_pose`` and arm ``q``, m (times the row scale)."""
    L = pc.model_layout
    x = np.zeros(L.nx)
    x[L.pose], x[L.arm] = base_pose, q
    p_b, R_b = pc.robot.frame_pose(np.zeros(3), q, TRAY_FRAME)  # the tray in base_link
    xs = ca.DM(x)
    rows = pc.payload_rows(xs, ca.DM(p_b), ca.DM(R_b), pc.sphere_centres(xs[L.pose], xs[L.arm]))
    return np.array([float(ca.evalf(r)) for r in rows]) * pc.config.obstacles.row_scale_m


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("payload_name", ["cup", "waiter", "seven"])
def test_every_shipped_robot_is_clear_of_every_shipped_payload_at_home(robot_name, payload_name):
    robot, payload = _robot(robot_name), _payload(payload_name)
    pc = PathConstraints(robot, payload, NmpcConfig())
    rows = _rows(pc, robot.home)
    assert rows.shape == (len(payload.objects),) == (pc.layout.payload.stop
                                                     - pc.layout.payload.start,)
    assert np.all(rows >= 0.0), rows
    lo, _ = pc.bounds()
    assert np.all(lo[pc.layout.payload] == 0.0)


def test_the_spheres_that_move_relative_to_the_tray():
    """The Jaco2's three tuned spheres all do; the UR5e's wrist 3 is fixed to the tray and its
    base and tray spheres are not the arm's."""
    jaco = default_model()
    pc = PathConstraints(jaco, CupConfig(), NmpcConfig())
    assert [pc.spheres[i].name for i in pc.tray_relative] == ["upper_arm", "elbow", "wrist"]
    ur = shipped_robot("ridgeback-ur5e")
    pc = PathConstraints(ur, CupConfig(), NmpcConfig())
    left_out = {s.name for i, s in enumerate(pc.spheres) if i not in pc.tray_relative}
    assert left_out == {"base_front", "base_rear", "tray", "wrist_3_link/segment/0"}


def test_the_tray_swung_back_into_the_forearm_violates_the_row():
    """The UR5e's wrist 2 turned 2.8 rad from home swings the tray back, the cup into the
    forearm: the geometric clearance and the NMPC's row are both negative; the row is the
    clearance less the margin, at most the smooth minimum's bound below it."""
    robot = shipped_robot("ridgeback-ur5e")
    cup = Payload.from_cup(CupConfig())
    pc = PathConstraints(robot, cup, NmpcConfig())
    q = robot.home.copy()
    q[4] += 2.8
    (clear,) = payload_clearances(robot, pc.spheres, cup, np.zeros(3), q)
    assert clear < -0.03
    base = (1.2, -0.4, 0.7)  # anywhere in the world: the same rows
    (row,) = _rows(pc, q, base)
    assert row < 0.0
    oc = NmpcConfig().obstacles
    margin = pc.payload_margins[0].max()
    assert margin == pytest.approx(oc.payload_margin_m)  # no pair is close at home
    assert row <= clear - margin + 1e-9
    assert row >= clear - margin - math.log(len(pc.tray_relative)) / oc.payload_sharpness
    # at home, clear by its margin
    (home,) = payload_clearances(robot, pc.spheres, cup, np.zeros(3), robot.home)
    assert home > oc.payload_margin_m


def test_a_pair_close_at_home_keeps_its_home_clearance():
    """The UR5e's wrist spheres reach into the waiter's rear glasses at home (coarse spheres):
    those pairs keep their home clearance less HOME_SLACK_M instead of the margin."""
    robot = shipped_robot("ridgeback-ur5e")
    waiter = _payload("waiter")
    pc = PathConstraints(robot, waiter, NmpcConfig())
    home = payload_clearances(robot, pc.spheres, waiter, np.zeros(3), robot.home)
    close = int(np.argmin(home))
    assert home[close] < 0.0
    assert pc.payload_margins[close].min() == pytest.approx(home[close] - HOME_SLACK_M)
    assert [c.name for c in payload_cores(waiter)] == [o.name for o in waiter.objects]
    assert len(tray_relative_spheres(robot, pc.spheres)) == pc.payload_margins.shape[1]
