"""controller.retime: the same path, a new timing that passes check-trajectory."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import default_model
from sloshless.controller.nonprehensile import support_margins
from sloshless.controller.payload import Payload
from sloshless.controller.retime import RetimeError, TrajectoryPath, retime, uniform_scaling
from sloshless.controller.retime.constraints import contact_fields, path_motion
from sloshless.controller.retime.path import grid
from sloshless.controller.trajectory_check import (
    G_UP,
    _interpolant,
    check_trajectory,
    load_trajectory,
    parse_request,
    tray_motion,
)

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))


@pytest.fixture(scope="module")
def robot():
    return default_model()


@pytest.fixture(scope="module")
def dash():
    return load_trajectory(EXAMPLES / "violent_dash.json")


@pytest.fixture(scope="module")
def dash_retimed(robot, dash):
    return retime(dash, robot=robot)


def test_retimed_violent_dash_passes_the_check_of_its_own_file(robot, dash, dash_retimed):
    assert dash_retimed.original.spills and dash_retimed.passes
    # the file as written and read back, judged afresh
    again = parse_request(json.loads(dash_retimed.request.model_dump_json()))
    verdict = check_trajectory(again, robot)
    assert not verdict.spills and verdict.violations == []
    assert [o.ok for o in verdict.objects] == [True] * len(verdict.objects)
    pts = again.joint_trajectory.points
    assert np.allclose(pts[0].velocities, 0.0) and np.allclose(pts[-1].velocities, 0.0)


def test_retimed_keeps_the_path_and_its_waypoints(dash, dash_retimed):
    original = _interpolant(dash.joint_trajectory)
    out = dash_retimed.request.joint_trajectory
    P = np.array([p.positions for p in out.points])
    # every new point is the original spline at its original time
    assert np.allclose(P, original(dash_retimed.s)[0], atol=1e-9)
    # every original waypoint is one of the new points
    for p in dash.joint_trajectory.points:
        assert np.min(np.abs(P - np.array(p.positions)).max(axis=1)) < 1e-9
    # between the points the replay stays on the curve
    t = np.array([p.t for p in out.points])
    mid = original(np.linspace(dash.joint_trajectory.points[0].t,
                               dash.joint_trajectory.points[-1].t, 20001))[0]
    replay = _interpolant(out)(0.5 * (t[1:] + t[:-1]))[0]
    dist = np.min(np.linalg.norm(replay[:, None, :] - mid[None, ::10, :], axis=2), axis=1)
    assert dist.max() < 2e-3


def test_retimed_is_shorter_than_the_uniform_scaling(robot, dash, dash_retimed):
    factor = uniform_scaling(dash, robot, original=dash_retimed.original)
    assert factor is not None and factor > 1.0  # the dash spills: slowed down
    assert dash_retimed.duration_s < factor * dash_retimed.original_duration_s


def test_the_rows_fields_are_support_margins_quantities(robot, dash) -> None:
    """The affine fields of a contact at a timing (u, x) give the same margins as
    support_margins of the tray motion at that timing (a stack, off-centre, a box)."""
    payload = Payload.model_validate([
        {"name": "saucer", "radius": 0.06, "height": 0.012, "mass": 0.15, "friction": 0.4,
         "position": [0.06, 0.02]},
        {"name": "espresso", "radius": 0.03, "height": 0.07, "mass": 0.08, "friction": 0.35,
         "on": "saucer", "position": [0.01, 0.0], "fill_height": 0.045},
        {"name": "napkins", "shape": "box", "size": [0.06, 0.04, 0.03], "mass": 0.1,
         "friction": 0.5, "position": [-0.08, -0.06]},
    ])
    path = TrajectoryPath(dash.joint_trajectory)
    s = grid(path, 40)
    m = path_motion(robot, path, s)
    rng = np.random.default_rng(3)
    u = rng.uniform(-2.0, 2.0, s.size)
    x = rng.uniform(0.0, 3.0, s.size)
    sd = np.sqrt(x)
    jt = dash.joint_trajectory
    cols = [jt.joint_names.index(n) for n in jt.joint_names[3:]]
    vel, acc = m.q_s * sd[:, None], m.q_s * u[:, None] + m.q_ss * x[:, None]
    mot = tray_motion(robot, m.q[:, :3], vel[:, :3], acc[:, :3], m.q[:, cols], vel[:, cols],
                      acc[:, cols])
    R = mot["R"]
    for ct in payload.contacts():
        f = {k: v.at(u, x) for k, v in contact_fields(m, ct).items()}
        r_w = np.einsum("sij,j->si", R, ct.com)
        a_com = (mot["a"] + np.cross(mot["alpha"], r_w)
                 + np.cross(mot["w"], np.cross(mot["w"], r_w)))
        f_com = np.einsum("sji,sj->si", R, a_com + G_UP)
        normal, slip, tips = support_margins(
            f_com.T, ct, alpha_tray=np.einsum("sji,sj->si", R, mot["alpha"]).T,
            omega_tray=np.einsum("sji,sj->si", R, mot["w"]).T)
        mu = ct.friction
        assert np.allclose(f["fz"], normal, atol=1e-9)
        assert np.allclose(mu * f["fz"] - np.sqrt(f["fx"] ** 2 + f["fy"] ** 2 + f["spin"] ** 2),
                           slip, atol=1e-9)
        if ct.footprint[0] == "circle":
            assert np.allclose(ct.footprint[1] * f["fz"] - np.hypot(f["zx"], f["zy"]),
                               tips[0], atol=1e-9)
        else:
            assert np.allclose(ct.footprint[1] * f["fz"] - np.abs(f["zx"]), tips[0], atol=1e-9)
            assert np.allclose(ct.footprint[2] * f["fz"] - np.abs(f["zy"]), tips[1], atol=1e-9)


def test_a_path_outside_the_joint_limits_is_refused(robot) -> None:
    data = json.loads((EXAMPLES / "gentle_carry.json").read_text())
    j2 = data["joint_names"].index("j2n6s300_joint_2")
    data["points"][4]["positions"][j2] = 0.3  # below 47 deg
    with pytest.raises(RetimeError, match="j2n6s300_joint_2 .* below its lower limit"):
        retime(parse_request(data), robot=robot)


def test_the_optimum_along_the_path_is_below_the_retimed_duration(robot, dash, dash_retimed):
    """IPOPT on the path with the pendulum, from the retimed timing: it converges, and without
    the retimer's margins it is faster, though not by more than a third."""
    from sloshless.controller.retime.optimal import optimal_duration

    opt = optimal_duration(dash, dash_retimed, robot=robot, intervals=30)
    assert opt.success, opt.status
    assert 0.66 * dash_retimed.duration_s < opt.duration_s < dash_retimed.duration_s
    assert opt.sd[0] == 0.0 and opt.sd[-1] == 0.0 and np.all(opt.sd[1:-1] > 0)


@pytest.mark.parametrize(("name", "with_base"), [("jackal-gen3", True), ("ridgeback-ur5e", True),
                                                 ("table-ur5e", False)])
def test_random_paths_are_drawn_for_any_arm_and_retimed(name: str, with_base: bool) -> None:
    """``bench retime --robot``'s paths: the robot's own joints (a 7-joint Gen3 too), the tray
    level within 8 deg along them, the base moving only where it can, timed within the robot's
    rate limits; and they retime to a timing that passes."""
    from sloshless.controller.angles import tilts_of
    from sloshless.controller.retime.random_paths import random_trajectory, step_shares
    from sloshless.controller.trajectory_check import tray_motion
    from tests.robots import shipped_robot

    robot = shipped_robot(name)
    data = random_trajectory(np.random.default_rng(3), 80, 4, with_base, robot=robot)
    req = parse_request(data, arm=robot.joint_names)
    jt = req.joint_trajectory
    assert jt.joint_names[-robot.n_arm:] == list(robot.joint_names)
    assert (jt.base_column(0) is not None) == with_base
    q = np.array([p.positions for p in jt.points])[:, -robot.n_arm:]
    z = np.zeros((len(q), 3))
    R = tray_motion(robot, z, z, z, q, np.zeros_like(q), np.zeros_like(q))["R"]
    assert np.degrees(tilts_of(R)).max() <= 8.0
    shares = step_shares(robot.n_arm)
    assert shares.size == robot.n_arm and shares[-3:].tolist() == [0.3] * 3
    original = check_trajectory(req, robot, payload=Payload.from_cup(CupConfig()))
    assert "velocity_limit" not in {v.kind for v in original.violations}
    res = retime(req, robot=robot, payload=Payload.from_cup(CupConfig()), original=original)
    assert res.passes


def test_random_paths_refuse_what_the_robot_cannot_do() -> None:
    from sloshless.controller.retime.random_paths import random_trajectory, step_shares
    from tests.robots import shipped_robot

    with pytest.raises(ValueError, match="fixed: it does not move"):
        random_trajectory(np.random.default_rng(0), 50, 3, True, robot=shipped_robot("table-ur5e"))
    with pytest.raises(ValueError, match="at least 4 joints"):
        step_shares(3)


def test_totg_timed_random_paths_use_the_scaled_limits_along_the_same_curve() -> None:
    """``timing="totg"``: the same waypoints' curve, timed within 0.6 of the rate and
    acceleration limits (the rate reached somewhere: time-optimal), at rest at both ends."""
    from sloshless.controller.retime.random_paths import random_trajectory

    robot = default_model()
    spline = random_trajectory(np.random.default_rng(4), 120, 3, False, robot=robot)
    totg = random_trajectory(np.random.default_rng(4), 120, 3, False, robot=robot,
                             timing="totg")
    q_s = np.array([p["positions"] for p in spline["points"]])
    q_t = np.array([p["positions"] for p in totg["points"]])
    assert q_t[0] == pytest.approx(q_s[0]) and q_t[-1] == pytest.approx(q_s[-1], abs=1e-6)
    v = np.array([p["velocities"] for p in totg["points"]])
    share = np.abs(v) / (0.6 * np.asarray(robot.velocity_limits))
    assert share.max() <= 1.0 + 1e-3 and share.max() > 0.95
    assert np.abs(v[0]).max() == 0.0 and np.abs(v[-1]).max() == 0.0
    with pytest.raises(ValueError, match="timing"):
        random_trajectory(np.random.default_rng(4), 50, 3, False, robot=robot, timing="fast")
