"""The payload: objects, stacks, liquids, and every bad payload named by object and field."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from sloshless.controller import nonprehensile
from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Payload, PayloadError
from tests.controller.waiter import WAITER


def _with(i: int, **change) -> list[dict]:
    objs = [dict(o) for o in WAITER]
    objs[i].update(change)
    return objs


def _error(objs) -> str:
    with pytest.raises(ValidationError) as exc:
        Payload.model_validate(objs)
    return exc.value.errors(include_url=False)[0]["msg"]


def test_stack_placements_contacts_and_liquids() -> None:
    p = Payload.model_validate(WAITER)
    places = p.placements()
    assert places[3] == pytest.approx([0.065, 0.0, 0.012])  # on the saucer's top
    contacts = {c.name: c for c in p.contacts()}
    assert contacts["espresso"].support == "saucer" and contacts["saucer"].support == "tray"
    esp = WAITER[3]
    water = 998.0 * np.pi * 0.03**2 * esp["fill_height"]
    assert contacts["espresso"].mass == pytest.approx(0.08 + water)
    assert contacts["saucer"].mass == pytest.approx(0.15 + 0.08 + water)  # carries the espresso
    assert contacts["saucer"].liquids == (1,) and contacts["left"].liquids == (0,)
    assert [lq.name for lq in p.liquids()] == ["left", "espresso"]
    assert p.liquids()[1].base == pytest.approx(places[3])


def test_one_cup_payload_matches_the_cup_contact_margins() -> None:
    cup = CupConfig()
    contact = Payload.from_cup(cup).contacts()[0]
    f, al, w = np.array([1.0, 0.5, 9.81]), np.array([0.3, -0.2, 0.5]), np.array([0.1, 0.2, 0.3])
    normal, slip, tips = nonprehensile.support_margins(f, contact, alpha_tray=al, omega_tray=w)
    old = nonprehensile.contact_margins(f, cup, alpha_tray=al, omega_tray=w)
    assert (normal, slip, tips[0]) == pytest.approx((old.normal, old.slip, old.tip))


def test_box_footprint_has_two_tip_rows() -> None:
    p = Payload.model_validate([{"name": "b", "shape": "box", "size": [0.1, 0.04, 0.2],
                                 "mass": 0.3, "friction": 0.5}])
    _, _, tips = nonprehensile.support_margins([2.5, 0.0, 9.81], p.contacts()[0])
    assert len(tips) == 2
    assert tips[0] > 0 > nonprehensile.support_margins([0.0, 2.5, 9.81], p.contacts()[0])[2][1]


@pytest.mark.parametrize(("objs", "expected"), [
    (_with(2, position=[-0.02, 0.0]), "payload[2] (saucer): position: overlaps 'left'"),
    (_with(0, position=[0.12, 0.0]), "payload[0] (left): position: off the tray"),
    (_with(3, on="plate"), "payload[3] (espresso): on: no object named 'plate'"),
    (_with(3, on="espresso"), "payload[3] (espresso): on: an object cannot stand on itself"),
    (_with(3, on="left"), "payload[3] (espresso): on: 'left' is an open container"),
    (_with(3, position=[0.05, 0.0]), "payload[3] (espresso): position: the base is not within"),
    (_with(3, fill_height=0.08), "fill_height: water at 0.08 m is above the rim"),
    (_with(1, name="left"), "payload[1] (left): name: duplicate object name"),
    (_with(0, radius=-1.0), "payload[0] (left): radius: Input should be greater than"),
    (_with(1, colour="red"), "payload[1] (bottle): colour: unknown field"),
])
def test_bad_payloads_name_the_object_and_field(objs, expected) -> None:
    assert expected in _error(objs)


def test_a_cycle_is_refused() -> None:
    objs = _with(2, on="espresso")
    assert "on: the stack makes a cycle" in _error(objs)


def test_check_takes_another_tray() -> None:
    p = Payload.model_validate(WAITER)
    p.check((0.28, 0.22))
    with pytest.raises(PayloadError, match="off the tray"):
        p.check((0.2, 0.2))


def test_tray_friction_scales_only_tray_contacts() -> None:
    p = Payload.model_validate(WAITER).with_tray_friction(0.5)
    assert [o.friction for o in p.objects] == pytest.approx([0.25, 0.13, 0.2, 0.35])


def test_as_payload_takes_a_payload_a_cup_or_a_list() -> None:
    from sloshless.controller.payload import as_payload

    p = Payload.model_validate(WAITER)
    assert as_payload(p) is p
    assert as_payload(CupConfig(friction=0.3)).objects[0].friction == 0.3
    assert as_payload(WAITER) == p and as_payload({"objects": WAITER}) == p
    with pytest.raises(PayloadError, match=r"^payload\[3\] \(espresso\): on: no object"):
        as_payload(_with(3, on="plate"))
    with pytest.raises(PayloadError, match=r"^payload\[0\] \(left\): radius: "):
        as_payload(_with(0, radius=-1.0))
    with pytest.raises(TypeError, match="payload must be"):
        as_payload(3)


def test_a_support_on_a_missing_object_is_one_line_not_a_crash() -> None:
    objs = [{"name": "a", "radius": 0.03, "height": 0.05, "mass": 0.1, "friction": 0.5, "on": "b"},
            {"name": "b", "radius": 0.05, "height": 0.05, "mass": 0.1, "friction": 0.5,
             "on": "zzz"}]
    assert "payload[1] (b): on: no object named 'zzz'" in _error(objs)
