"""Fuzzed trajectory-check files (controller.trajectory_schema, trajectory_check.parse_request):
every input is a request whose numbers are all finite, or one line naming the file and the
field; a valid request gets a verdict with finite figures (violent ones too: spills, steps and
diverging water are verdicts), or one line saying why it cannot be replayed."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from hypothesis import example, given
from hypothesis import strategies as st

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.trajectory_check import check_trajectory, decode_json, parse_request
from sloshless.controller.trajectory_schema import CheckOptions, TrajectoryCheckRequest
from tests.fuzz.strategies import (
    FUZZ,
    assert_finite,
    assert_one_line,
    json_value,
    mutated,
    mutated_text,
)

EXAMPLES = Path(str(resources.files("sloshless.controller.data").joinpath("examples")))
HOME = list(kin.HOME_Q)
NAMES = ["base_x", "base_y", "base_yaw", *kin.ARM_JOINTS]
#: A MoveIt-style plan: velocities and accelerations at every point, a payload of two cups,
#: options; and the shipped examples (ROS 1 durations, a cup).
MOVEIT = {
    "joint_trajectory": {
        "header": {"frame_id": "odom"}, "joint_names": NAMES,
        "points": [
            {"positions": [0.0, 0.0, 0.0, *HOME], "velocities": [0.0] * 9,
             "accelerations": [0.0] * 9, "time_from_start": {"sec": 0, "nanosec": 0}},
            {"positions": [0.3, 0.0, 0.1, *HOME], "velocities": [0.4, 0.0, 0.1, *[0.0] * 6],
             "accelerations": [0.0] * 9, "time_from_start": {"sec": 1, "nanosec": 0}},
            {"positions": [0.6, 0.0, 0.2, *HOME], "velocities": [0.0] * 9,
             "accelerations": [0.0] * 9, "time_from_start": {"sec": 2, "nanosec": 500000000}},
        ]},
    "payload": [{"name": "left", "radius": 0.035, "height": 0.10, "mass": 0.05, "friction": 0.5,
                 "position": [0.0, 0.06], "fill_height": 0.07},
                {"name": "right", "radius": 0.035, "height": 0.10, "mass": 0.05,
                 "friction": 0.5, "position": [0.0, -0.06], "fill_height": 0.07}],
    "options": {"sample_rate_hz": 100, "settle_s": 0.5},
}
BASES = [MOVEIT, *(json.loads((EXAMPLES / f).read_text())
                   for f in ("gentle_carry.json", "violent_dash.json"))]
#: What the check accepts and ignores (ROS's header, efforts, an empty multi-DOF part).
IGNORED = {"joint_trajectory": {"header": True, "points": {"__all__": {"effort"}}},
           "multi_dof_joint_trajectory": True}
#: Quick replays for the verdicts (a few hundred samples).
QUICK = CheckOptions(sample_rate_hz=50.0, settle_s=0.5)


def check_verdict(request: TrajectoryCheckRequest) -> None:
    """A short valid request gets a verdict with finite figures, or one line (a payload off the
    tray, joint rates no robot has)."""
    jt = request.joint_trajectory
    if jt.points[-1].t - jt.points[0].t > 10.0:
        return  # long replays are the benchmarks' business, not the fuzzer's
    try:
        result = check_trajectory(request, options=QUICK)
    except ValueError as exc:
        assert_one_line(exc)
    else:
        assert_finite(result, "verdict")
        assert result.spills == bool(result.violations)


def _parse(data: object) -> None:
    try:
        request = parse_request(data, source="fuzz.json")
    except ValueError as exc:
        assert assert_one_line(exc).startswith("fuzz.json: ")
    else:
        assert_finite(request.model_dump(exclude=IGNORED), "request")
        check_verdict(request)


def _with_time(t: object) -> dict:
    d = json.loads(json.dumps(BASES[1]))
    d["points"][1]["time_from_start"] = t
    return d


@FUZZ
@given(st.sampled_from(BASES).flatmap(lambda b: mutated(b, max_mutations=4)))
@example(data=_with_time(10**400))  # OverflowError from math.isfinite of a huge int
@example(data=_with_time({"secs": 10**400, "nsecs": 0}))  # OverflowError in float(secs)
def test_mutated_trajectories_parse_or_get_one_line(data) -> None:
    _parse(data)


@FUZZ
@given(json_value)
def test_any_json_value_is_refused_in_one_line(data) -> None:
    _parse(data)


@FUZZ
@given(st.sampled_from(BASES).map(json.dumps).flatmap(mutated_text))
@example(text='{"joint_names": ["base_x"], "points": [' * 3)  # truncated
def test_mutated_json_text_decodes_and_parses_or_gets_one_line(text) -> None:
    try:
        data = decode_json(text, "fuzz.json")
    except ValueError as exc:
        assert assert_one_line(exc).startswith("fuzz.json: ")
    else:
        _parse(data)


@st.composite
def violent(draw: st.DrawFn) -> dict:
    """A base dash or an arm swing at up to 3x the robot's speed, timed uniformly over 2 to 40
    points, from full speed or from rest, with or without the points' velocities (MoveIt's)."""
    n = draw(st.integers(2, 40))
    T = draw(st.floats(0.01, 3.0))
    v = draw(st.floats(-6.0, 6.0))
    joint = draw(st.sampled_from([0, 2, 3, 7]))
    with_v = draw(st.booleans())
    points = []
    for k in range(n):
        t = T * k / (n - 1)
        pos = [0.0, 0.0, 0.0, *HOME]
        pos[joint] += v * t
        p = {"positions": pos, "time_from_start": t}
        if with_v:
            p["velocities"] = [v if j == joint else 0.0 for j in range(9)]
        points.append(p)
    return {"joint_names": NAMES, "points": points}


@FUZZ
@given(violent())
@example(data={"joint_names": NAMES, "points": [  # a 1 cm dash in 10 ms: the water diverges
    {"positions": [0.01 * k / 10, 0, 0, *HOME], "time_from_start": 0.001 * k}
    for k in range(11)]})
def test_violent_trajectories_get_a_verdict(data) -> None:
    """The issue's case: a trajectory that starts at full speed, however violent (within rates
    a robot could have), is a verdict with finite figures, never an error (the water's
    divergence was one); a start from full speed is a velocity step there."""
    result = check_trajectory(parse_request(data), options=QUICK)
    assert_finite(result, "verdict")
    first = data["points"][0].get("velocities", [0.0])
    kinds = {v.kind for v in result.violations}
    if any(abs(x) > 1e-3 for x in first):
        assert "velocity_step" in kinds and result.spills
    if result.max_slosh_deg >= 90.0:  # the surface passed vertical: spilled
        assert "spill" in kinds
