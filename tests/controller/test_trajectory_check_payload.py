"""The trajectory check with a payload: each liquid driven by its own container, every contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Payload
from sloshless.controller.trajectory_check import check_trajectory, parse_request

NAMES = ["base_x", "base_y", "base_yaw", *kin.ARM_JOINTS]
HOME = list(kin.HOME_Q)
FAST = {"sample_rate_hz": 250.0, "settle_s": 1.0}
TWO_CUPS = [
    {"name": "outer", "radius": 0.035, "height": 0.10, "mass": 0.05, "friction": 0.8,
     "position": [0.09, 0.0], "fill_height": 0.07},
    {"name": "inner", "radius": 0.035, "height": 0.10, "mass": 0.05, "friction": 0.8,
     "position": [-0.09, 0.0], "fill_height": 0.07},
]
STACK = [
    {"name": "saucer", "radius": 0.065, "height": 0.012, "mass": 0.15, "friction": 0.4,
     "position": [0.065, 0.0]},
    {"name": "espresso", "radius": 0.03, "height": 0.07, "mass": 0.08, "friction": 0.35,
     "on": "saucer", "position": [0.0, 0.0], "fill_height": 0.045},
]


def _body(points, **extra) -> dict:
    return {"joint_names": NAMES, "options": FAST,
            "points": [{"positions": list(p), "time_from_start": t} for t, p in points], **extra}


def _turn(angle: float, T: float, n: int = 5) -> list:
    """Turn on the spot by ``angle`` rad in ``T`` s (smooth)."""
    s = [10 * u**3 - 15 * u**4 + 6 * u**5 for u in np.linspace(0, 1, n)]
    return [(T * k / (n - 1), [0.0, 0.0, angle * s[k], *HOME]) for k in range(n)]


def _dash(dx: float, T: float, n: int = 4) -> list:
    s = [10 * u**3 - 15 * u**4 + 6 * u**5 for u in np.linspace(0, 1, n)]
    return [(T * k / (n - 1), [dx * s[k], 0.0, 0.0, *HOME]) for k in range(n)]


def test_the_outer_cup_of_a_turn_sloshes_more() -> None:
    """The tray's x axis points away from the base: the cup at +x rides the bigger circle."""
    r = check_trajectory(parse_request(_body(_turn(math.pi, 2.5), payload=TWO_CUPS)))
    by = {o.name: o for o in r.objects}
    assert list(by) == ["outer", "inner"] and all(o.liquid for o in r.objects)
    assert by["outer"].max_slosh_deg > by["inner"].max_slosh_deg * 1.2
    assert by["outer"].min_spill_margin < by["inner"].min_spill_margin
    assert r.min_spill_margin == pytest.approx(by["outer"].min_spill_margin)
    # the same cup alone at the tray origin rides a circle in between
    alone = check_trajectory(parse_request(_body(_turn(math.pi, 2.5),
                                                 cup=CupConfig(fill_height=0.07, friction=0.8))))
    assert by["inner"].max_slosh_deg < alone.max_slosh_deg < by["outer"].max_slosh_deg


def test_a_stack_is_checked_contact_by_contact() -> None:
    gentle = check_trajectory(parse_request(_body(_dash(0.3, 3.0), payload=STACK)))
    assert not gentle.spills and [o.name for o in gentle.objects] == ["saucer", "espresso"]
    assert all(o.ok for o in gentle.objects)
    saucer, espresso = gentle.objects
    assert not saucer.liquid and saucer.min_spill_margin == 1.0 and espresso.liquid
    # a hard dash: 0.35 g holds the espresso on the saucer less than 0.4 g holds the saucer
    hard = check_trajectory(parse_request(_body(_dash(1.2, 1.0), payload=STACK)))
    by = {o.name: o for o in hard.objects}
    assert "slip" in by["espresso"].violations and not by["espresso"].ok
    assert by["espresso"].min_slip_margin < by["saucer"].min_slip_margin
    slips = [v for v in hard.violations if v.kind == "slip"]
    assert {v.object for v in slips} >= {"espresso"}
    assert any(v.detail == "espresso: it slides on 'saucer'" for v in slips)
    assert hard.min_slip_margin == pytest.approx(min(o.min_slip_margin for o in hard.objects))


def test_payload_argument_and_bad_payloads() -> None:
    body = _body(_dash(0.3, 3.0))
    one = check_trajectory(parse_request(body), payload=Payload.model_validate(STACK))
    assert [o.name for o in one.objects] == ["saucer", "espresso"]
    assert one.cup.radius == 0.065  # the first object as a cup
    with pytest.raises(ValueError, match="either payload or cup"):
        parse_request({**body, "payload": STACK, "cup": {}})
    bad = [dict(STACK[0]), {**STACK[1], "on": "plate"}]
    with pytest.raises(ValueError, match=r"payload.*\(espresso\): on: no object named 'plate'"):
        parse_request({**body, "payload": bad})
    with pytest.raises(ValueError, match=r"\(espresso\): on: no object named 'plate'"):
        check_trajectory(parse_request(body), payload=bad)


def test_the_track_is_what_the_verdict_judged() -> None:
    """``check_with_track``: the same verdict as ``check_trajectory``, and per sample the robot
    where the file puts it, the tray where the kinematics put it, each liquid's surface and
    margin (the least margin is the verdict's, the slosh angle the verdict's peak)."""
    from sloshless.controller.kinematics import TRAY_FRAME, default_model
    from sloshless.controller.trajectory_check import check_with_track

    body = parse_request(_body(_dash(0.6, 1.2), payload=[*STACK, TWO_CUPS[1]]))
    result, track = check_with_track(body)
    assert result == check_trajectory(body)
    S, robot = result.samples, default_model()
    assert track.t.shape == (S,) and track.t[-1] == pytest.approx(result.checked_s)
    assert track.base.shape == (S, 3) and track.q.shape == (S, len(robot.joint_names))
    assert track.liquids == (1, 2)  # the espresso (on the saucer) and the inner cup
    assert track.surface_normals.shape == (2, S, 3) and track.spill_margins.shape == (2, S)
    assert track.spill_margins.min() == pytest.approx(result.min_spill_margin)
    for k in (0, S // 3, S - 1):
        p, R = robot.frame_pose(tuple(track.base[k]), track.q[k], TRAY_FRAME)
        assert track.tray_position[k] == pytest.approx(p, abs=1e-9)
        assert track.tray_rotation[k] == pytest.approx(R, abs=1e-9)
    assert track.base[0, 0] == pytest.approx(0.0) and track.base[-1, 0] == pytest.approx(0.6)
    n = track.surface_normals
    assert np.linalg.norm(n, axis=2) == pytest.approx(np.ones((2, S)))
    assert n[:, 0] == pytest.approx(np.array([[0, 0, 1], [0, 0, 1]]))  # calm at the start
    tilt = np.degrees(np.arccos(np.clip(n[..., 2], -1, 1))).max(axis=1)
    by = {o.name: o for o in result.objects}
    assert tilt == pytest.approx([by["espresso"].max_slosh_deg, by["inner"].max_slosh_deg],
                                 rel=1e-6)
    assert track.payload.objects[1].name == "espresso"
