"""The trajectory spill check: kinematics of the replay, verdicts, input mapping, bad files."""

from __future__ import annotations

import copy
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.trajectory_check import (
    UNBOUNDED_MARGIN,
    check_trajectory,
    load_trajectory,
    parse_request,
    tray_motion,
)
from sloshless.controller.trajectory_schema import CheckOptions

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))
NAMES = ["base_x", "base_y", "base_yaw", *kin.ARM_JOINTS]
HOME = list(kin.HOME_Q)
FAST = {"sample_rate_hz": 250.0, "settle_s": 1.0}


def _traj(points, names=NAMES, **extra) -> dict:
    return {"joint_names": list(names),
            "points": [{"positions": list(p), "time_from_start": t} for t, p in points], **extra}


def _move(dx=0.3, T=3.0, dq=(0.0,) * 6, n=4) -> list:
    s = [10 * u**3 - 15 * u**4 + 6 * u**5 for u in np.linspace(0, 1, n)]
    return [(T * k / (n - 1), [dx * s[k], 0.0, 0.0, *(np.add(HOME, np.multiply(dq, s[k])))])
            for k in range(n)]


def _kinds(result) -> set[str]:
    return {v.kind for v in result.violations}


def test_gentle_example_passes() -> None:
    result = check_trajectory(load_trajectory(EXAMPLES / "gentle_carry.json"))
    assert result.spills is False and result.violations == []
    assert result.min_spill_margin > 0.9 and result.max_slosh_deg < 2.0
    assert result.duration_s == pytest.approx(8.0)
    assert result.checked_s == pytest.approx(10.0)  # 2 s of settling after the last point
    assert result.min_slip_margin > 0 and result.min_tip_margin > 0
    assert result.max_tray_speed_mps > 0.05  # it does move


def test_violent_example_spills() -> None:
    result = check_trajectory(load_trajectory(EXAMPLES / "violent_dash.json"))
    assert result.spills and result.water_spilled
    spill = next(v for v in result.violations if v.kind == "spill")
    assert 0.0 < spill.first_time_s < result.checked_s
    assert spill.worst == pytest.approx(result.min_spill_margin) and spill.worst < 0
    assert result.max_slosh_deg > math.degrees(math.atan(0.03 / 0.035))  # the rim angle
    assert "velocity_limit" not in _kinds(result)  # it spills within the robot's limits


def test_replayed_tray_motion_equals_finite_differences_of_the_pose() -> None:
    robot = default_model()
    rng = np.random.default_rng(0)
    c = rng.normal(0, 1, (9, 3))  # base (3) + arm (6) as sums of sines

    def path(t, k=0):
        w = np.array([1.3, 2.1, 0.7])
        ph = np.array([0.2, 1.0, 2.0])
        terms = [np.sin(w * t + ph), np.cos(w * t + ph) * w, -np.sin(w * t + ph) * w**2]
        return 0.2 * c @ terms[k]

    ts = np.array([0.3, 1.1, 2.4])
    X, dX, ddX = (np.stack([path(t, k) for t in ts]) for k in range(3))
    X[:, 3:] += HOME
    mot = tray_motion(robot, X[:, :3], dX[:, :3], ddX[:, :3], X[:, 3:], dX[:, 3:], ddX[:, 3:])
    h = 1e-4
    for i, t in enumerate(ts):
        def pose(tt):
            x = path(tt)
            return robot.frame_pose(x[:3], x[3:] + HOME, TRAY_FRAME)

        (pm, Rm), (p0, R0), (pp, Rp) = pose(t - h), pose(t), pose(t + h)
        np.testing.assert_allclose(mot["p"][i], p0, atol=1e-12)
        np.testing.assert_allclose(mot["v"][i], (pp - pm) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(mot["a"][i], (pp - 2 * p0 + pm) / h**2, atol=1e-4)
        W = (Rp - Rm) / (2 * h) @ R0.T
        np.testing.assert_allclose(mot["w"][i], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-6)

        def omega(tt):
            (_, Ra), (_, Rb) = pose(tt - h), pose(tt + h)
            Wt = (Rb - Ra) / (2 * h) @ pose(tt)[1].T
            return np.array([Wt[2, 1], Wt[0, 2], Wt[1, 0]])

        np.testing.assert_allclose(mot["alpha"][i], (omega(t + h) - omega(t - h)) / (2 * h),
                                   atol=1e-3)


def test_time_formats_and_wrappings_agree() -> None:
    base = _traj(_move(), options=FAST)
    ros1, ros2, wrapped = copy.deepcopy(base), copy.deepcopy(base), {"options": FAST}
    for p in ros1["points"]:
        t = p["time_from_start"]
        p["time_from_start"] = {"secs": int(t), "nsecs": round((t - int(t)) * 1e9)}
    for p in ros2["points"]:
        t = p["time_from_start"]
        p["time_from_start"] = {"sec": int(t), "nanosec": round((t - int(t)) * 1e9)}
    wrapped["joint_trajectory"] = {"joint_names": base["joint_names"], "points": base["points"],
                                   "header": {"frame_id": "odom"}}
    results = [check_trajectory(parse_request(d)) for d in (base, ros1, ros2, wrapped)]
    for r in results[1:]:
        assert r.model_dump() == results[0].model_dump()


def test_joints_are_mapped_by_name() -> None:
    pts = _move(dx=0.4, dq=(0.2, 0.1, -0.1, 0.0, 0.1, 0.0))
    ref = check_trajectory(parse_request(_traj(pts, options=FAST)))
    order = [8, 2, 5, 0, 7, 3, 1, 6, 4]
    shuffled = _traj([(t, [p[i] for i in order]) for t, p in pts],
                     names=[NAMES[i] for i in order], options=FAST)
    assert check_trajectory(parse_request(shuffled)).model_dump() == ref.model_dump()
    planar = _traj(pts, names=["virtual_joint/x", "virtual_joint/y", "virtual_joint/theta",
                               *kin.ARM_JOINTS], options=FAST)
    assert check_trajectory(parse_request(planar)).model_dump() == ref.model_dump()


def test_missing_base_stands_at_the_origin() -> None:
    pts = _move(dx=0.0, dq=(0.3, 0, 0, 0, 0, 0))
    with_base = check_trajectory(parse_request(_traj(pts, options=FAST)))
    arm_only = check_trajectory(parse_request(
        _traj([(t, p[3:]) for t, p in pts], names=kin.ARM_JOINTS, options=FAST)))
    assert arm_only.model_dump() == with_base.model_dump()


def test_velocities_in_the_points_shape_the_interpolation() -> None:
    # Hermite with the given (zero) velocities vs the clamped spline: same end states, and the
    # given velocities are honoured (a trajectory whose points say "at rest" everywhere moves
    # in steps, so its peak tray speed differs).
    pts = _move(dx=0.5, T=3.0)
    plain = check_trajectory(parse_request(_traj(pts, options=FAST)))
    d = _traj(pts, options=FAST)
    for p in d["points"]:
        p["velocities"] = [0.0] * 9
    stepped = check_trajectory(parse_request(d))
    assert stepped.max_tray_speed_mps != pytest.approx(plain.max_tray_speed_mps, rel=1e-3)
    for p in d["points"]:
        p["accelerations"] = [0.0] * 9
    quintic = check_trajectory(parse_request(d))
    assert quintic.max_tray_acc_mps2 != pytest.approx(stepped.max_tray_acc_mps2, rel=1e-3)


def test_limits_and_nonholonomic_violations_name_the_joint() -> None:
    # Joint 2 beyond its upper limit (313 deg) and joint 4 faster than 48 deg/s.
    over = _move(dx=0.0, T=2.0, dq=(0, math.radians(313) - HOME[1] + 0.1, 0, 1.5, 0, 0))
    r = check_trajectory(parse_request(_traj(over, options=FAST)))
    kinds = {(v.kind, v.detail) for v in r.violations}
    assert ("joint_limit", "j2n6s300_joint_2 (upper)") in kinds
    assert ("velocity_limit", "j2n6s300_joint_4") in kinds
    lim = next(v for v in r.violations if v.detail == "j2n6s300_joint_4")
    assert lim.worst > lim.limit == pytest.approx(kin.VELOCITY_LIMITS[3])
    assert r.spills
    # A base sliding sideways breaks the Jackal's nonholonomic constraint.
    side = [(t, [0.0, p[0], 0.0, *p[3:]]) for t, p in _move(dx=0.3)]
    r = check_trajectory(parse_request(_traj(side, options=FAST)))
    assert _kinds(r) == {"nonholonomic"}
    # Too fast a base.
    fast = _move(dx=6.0, T=3.0)
    r = check_trajectory(parse_request(_traj(fast, options=FAST)))
    assert ("velocity_limit", "base forward speed") in {(v.kind, v.detail) for v in r.violations}


def test_tilting_the_tray_slides_the_cup() -> None:
    # Joint 6 rolls the hand (and the tray) about the approach axis: 35 deg > atan(mu) = 26.6.
    tilt = _move(dx=0.0, T=6.0, dq=(0, 0, 0, 0, 0, math.radians(35.0)), n=6)
    r = check_trajectory(parse_request(_traj(tilt, options=FAST)))
    assert r.max_tray_tilt_deg > 30.0
    assert "slip" in _kinds(r)
    slip = next(v for v in r.violations if v.kind == "slip")
    assert slip.worst < 0 and slip.duration_s > 0.5


def test_cup_argument_and_options_override_the_file() -> None:
    d = json.loads((EXAMPLES / "violent_dash.json").read_text())
    request = parse_request(d)
    calm = check_trajectory(request, cup=request.cup.model_copy(update={"damping_ratio": 0.5}))
    assert not calm.water_spilled  # a heavily damped liquid does not spill
    short = check_trajectory(request, options=CheckOptions(settle_s=0.0, sample_rate_hz=200.0))
    assert short.checked_s == pytest.approx(short.duration_s)


def test_a_ramp_that_stops_hard_spills_after_the_last_point_is_caught_by_settling() -> None:
    # The slosh peaks after the robot has stopped: the settle phase must see it.
    pts = [(0.0, [0, 0, 0, *HOME]), (0.6, [0.45, 0, 0, *HOME]), (0.8, [0.55, 0, 0, *HOME])]
    r0 = check_trajectory(parse_request(_traj(pts, options={"settle_s": 0.0})))
    r2 = check_trajectory(parse_request(_traj(pts, options={"settle_s": 2.0})))
    assert r2.max_slosh_deg > r0.max_slosh_deg


@pytest.mark.parametrize(("mutate", "needle"), [
    (lambda d: d["points"][1]["positions"].pop(), "points.1.positions"),
    (lambda d: d["points"][2].update(time_from_start=0.5), "points.2.time_from_start"),
    (lambda d: d["joint_names"].__setitem__(0, "wheel_left"), "unknown joints ['wheel_left']"),
    (lambda d: d["points"][0]["positions"].__setitem__(4, float("nan")), "finite"),
    (lambda d: d["points"][0].update(time_from_start=float("nan")), "time_from_start"),
    (lambda d: d["joint_names"].__setitem__(1, "base_x"), "duplicated ['base_x']"),
    (lambda d: d["joint_names"].pop() and [p["positions"].pop() for p in d["points"]],
     "missing arm joints ['j2n6s300_joint_6']"),
    (lambda d: d.update(points=d["points"][:1]), "points"),
    (lambda d: d["points"][1].update(velocities=[0.0] * 3), "points.1.velocities"),
    (lambda d: d.update(colour="blue"), "colour"),
    (lambda d: d["points"][0].update(time_from_start={"secs": 1, "nanosec": 2}), "ROS"),
    (lambda d: d.update(cup={"radius": -1}), "cup.radius"),
    (lambda d: d.update(options={"sample_rate_hz": 1e6}), "options.sample_rate_hz"),
    (lambda d: d.update(multi_dof_joint_trajectory={"joint_names": ["virtual"]}),
     "multi_dof_joint_trajectory"),
    (lambda d: d["points"][1]["positions"].__setitem__(0, 1e300), "points.1.positions: "),
])
def test_bad_files_get_one_clear_error_naming_the_field(mutate, needle) -> None:
    d = _traj(_move())
    mutate(d)
    with pytest.raises(ValueError) as err:
        parse_request(d, source="t.json")
    message = str(err.value)
    assert message.startswith("t.json: ") and needle in message
    assert "\n" not in message


def test_unreadable_and_non_json_files(tmp_path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json: not valid JSON"):
        load_trajectory(bad)
    with pytest.raises(ValueError, match="cannot read"):
        load_trajectory(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="cannot read"):
        load_trajectory(tmp_path)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    with pytest.raises(ValueError, match="deep.json: JSON nested too deeply"):
        load_trajectory(deep)


def test_time_stamps_in_the_wrong_unit_are_refused_not_simulated() -> None:
    """A 3 s move stamped in microseconds: the base at ~10^5 m/s, no robot's motion (caught
    between the points although the 500 Hz replay samples only its two ends)."""
    d = _traj([(t * 1e-6, p) for t, p in _move()])
    with pytest.raises(ValueError, match="moves base_x at .* m/s .* seconds"):
        check_trajectory(parse_request(d))


def _dash(n: int, T: float, v: float = 2.0, velocities: bool = True) -> dict:
    """A base dash at ``v`` m/s timed uniformly from full speed (MoveIt-style: every point has
    its velocities), ``n`` points over ``T`` s."""
    d = _traj([(T * k / (n - 1), [v * T * k / (n - 1), 0.0, 0.0, *HOME]) for k in range(n)])
    if velocities:
        for p in d["points"]:
            p["velocities"] = [v] + [0.0] * 8
    return d


def _by_kind(result, kind: str):
    return [v for v in result.violations if v.kind == kind]


@pytest.mark.parametrize("n", [2, 11])
def test_a_dash_from_full_speed_is_a_velocity_step_and_spills_at_its_start(n) -> None:
    """Velocities of 2 m/s at the first and last points: from rest to 2 m/s at t = 0 and back
    after the end, two unbounded accelerations (once passed as calm: the spline kept the given
    velocities but the replay smoothed the steps away)."""
    r = check_trajectory(parse_request(_dash(n, 1.0)))
    assert r.spills and r.water_spilled
    (step,) = _by_kind(r, "velocity_step")
    assert step.detail.startswith("base_x (from rest at the first point and to rest after")
    assert (step.first_time_s, step.count, step.worst, step.unit) == (0.0, 2, 2.0, "m/s")
    (spill,) = _by_kind(r, "spill")
    assert 0.0 < spill.first_time_s < 0.05  # the kick throws the water over the rim at once
    assert "after the velocity step at 0 s" in spill.detail
    (slip,) = _by_kind(r, "slip")  # no friction holds an unbounded acceleration
    assert slip.first_time_s == 0.0 and slip.count == 2 and slip.worst == UNBOUNDED_MARGIN
    assert "lift" not in _kinds(r)  # a level, horizontal step presses no less on the tray
    assert r.objects[0].violations == ["slip", "spill", "tip"]
    # The same positions without velocities: a clamped spline, no step, still a spill.
    plain = check_trajectory(parse_request(_dash(n, 1.0, velocities=False)))
    assert "velocity_step" not in _kinds(plain) and plain.water_spilled


def test_the_base_is_held_to_the_robot_files_speed_limits() -> None:
    """The Jackal's 1.9 m/s (base.limits.speed.linear), unless the options say otherwise."""
    d = _dash(11, 1.0, v=1.95)
    r = check_trajectory(parse_request(d))
    limit = _by_kind(r, "velocity_limit")
    assert [v.detail for v in limit] == ["base forward speed"] and limit[0].limit == 1.9
    d["options"] = {"base_max_speed": 2.0}
    assert not _by_kind(check_trajectory(parse_request(d)), "velocity_limit")


def test_end_velocities_given_without_the_others_clamp_the_spline() -> None:
    """Velocities only at the first and last points: the spline starts and ends at them (it
    was clamped at rest, which let the dash overshoot 1.8 m/s between the points instead, past
    the Jackal's 1.9 m/s)."""
    d = _dash(11, 1.0, v=1.8, velocities=False)
    for p in (d["points"][0], d["points"][-1]):
        p["velocities"] = [1.8] + [0.0] * 8
    r = check_trajectory(parse_request(d))
    assert r.max_tray_speed_mps == pytest.approx(1.8, abs=1e-6)  # a straight 1.8 m/s line
    assert "velocity_limit" not in _kinds(r)
    assert _by_kind(r, "velocity_step")[0].count == 2


def test_a_step_to_rest_after_the_last_point_is_judged_there() -> None:
    """A gentle ramp that ends at 0.3 m/s: the stop after it is the step, at its time."""
    d = _traj([(0.0, [0, 0, 0, *HOME]), (2.0, [0.3, 0, 0, *HOME])], options=FAST)
    d["points"][0]["velocities"] = [0.0] * 9
    d["points"][1]["velocities"] = [0.3] + [0.0] * 8
    r = check_trajectory(parse_request(d))
    (step,) = _by_kind(r, "velocity_step")
    assert step.first_time_s == 2.0 and step.count == 1 and "to rest after" in step.detail
    assert all(v.first_time_s >= 2.0 for v in r.violations)  # nothing before the stop
    assert _by_kind(r, "slip")[0].first_time_s == 2.0


def test_velocities_within_the_tolerance_count_as_rest() -> None:
    d = _traj(_move(), options=FAST)
    rest = copy.deepcopy(d)
    for p in rest["points"]:
        p["velocities"] = [0.0] * 9
    for p in d["points"]:
        p["velocities"] = [5e-4] + [0.0] * 8
    d["points"][1]["velocities"] = d["points"][2]["velocities"] = [0.0] * 9
    near = check_trajectory(parse_request(d))
    assert "velocity_step" not in _kinds(near)
    assert near.spills == check_trajectory(parse_request(rest)).spills
    d["options"] = {**FAST, "velocity_step_tolerance": 1e-4}
    assert "velocity_step" in _kinds(check_trajectory(parse_request(d)))


def test_a_diverging_pendulum_is_a_spill_at_its_time_not_an_error() -> None:
    """A 1 cm dash in 10 ms (uniformly timed, no velocities): ~10^4 m/s^2 at the tray; the
    slosh state leaves the floats. Once refused as bad input with the drive of its last step;
    now the spill, dated, with the drive there."""
    r = check_trajectory(parse_request(_dash(101, 0.01, velocities=False)))
    assert r.spills and r.water_spilled and r.objects[0].water_spilled
    (spill,) = _by_kind(r, "spill")
    assert 0.0 < spill.first_time_s <= 0.01
    assert "diverged at" in spill.detail and "the water is thrown out" in spill.detail
    f_cup = float(spill.detail.split("|f_cup| = ")[1].split(" ")[0])
    assert f_cup > 1000.0  # the violent drive that spilled it, not gravity
    assert spill.worst == r.min_spill_margin == -1000.0 and r.max_slosh_deg == 180.0


def test_an_omni_base_may_slide_sideways_and_its_tracker_follows() -> None:
    """The same sideways slide on the UR5e's omni base is no violation; the tracker sends it
    as the base's sideways speed."""
    from sloshless.controller.interface import RobotState
    from sloshless.controller.trajectory_tracker import JointTrajectoryTracker
    from tests.robots import shipped_robot

    omni = shipped_robot("ridgeback-ur5e")
    names = ["base_x", "base_y", "base_yaw", *omni.joint_names]
    side = [(t, [0.0, p[0], 0.0, *omni.home]) for t, p in _move(dx=0.3)]
    req = parse_request(_traj(side, names, options=FAST), arm=omni.joint_names)
    assert "nonholonomic" not in _kinds(check_trajectory(req, robot=omni))
    tracker = JointTrajectoryTracker(omni, req.joint_trajectory)
    state = RobotState(t=0.0, base_pose=np.zeros(3), base_twist=np.zeros(3),
                       q=np.array(omni.home), dq=np.zeros(6))
    tracker.set_goal(tracker.final_goal(), state)
    state.t = 1.5  # mid-slide: sideways at the reference's speed, not forward
    cmd = tracker.step(state)
    assert cmd.vy > 0.1 and abs(cmd.v) < 1e-6 and abs(cmd.omega) < 1e-6
