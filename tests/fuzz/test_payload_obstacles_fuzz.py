"""Fuzzed payloads (controller.payload, ``PUT /api/payload``'s body) and obstacles
(controller.obstacles, ``POST /api/obstacles``'s body): every input is a valid object whose
numbers, and those the loop derives from it, are all finite, or a clear one-line error."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st
from pydantic import ValidationError

from sloshless.app.api.handlers import validation_errors
from sloshless.app.schemas import CupRequest, PayloadRequest, payload_error_field
from sloshless.app.schemas.twin import WAITER_PAYLOAD
from sloshless.controller.obstacles import Obstacle, ObstacleError, parse_obstacles
from sloshless.controller.payload import Payload, PayloadError, as_payload
from sloshless.controller.slosh import SloshParams
from tests.fuzz.strategies import (
    FUZZ,
    assert_finite,
    assert_one_line,
    json_value,
    mutated,
)

OBSTACLES = [
    {"name": "pillar", "shape": "cylinder", "radius": 0.15, "height": 2.0,
     "position": [1.6, 0.0, 0.0]},
    {"name": "ball", "shape": "sphere", "radius": 0.11, "position": [1.885, -2.067, 0.774],
     "velocity": [0.0, 2.67, 3.68], "ballistic": True, "launch_t": 0.451},
    {"name": "walker", "shape": "box", "size": [0.4, 0.3, 1.8], "position": [2.0, 1.0, 0.0],
     "velocity": [0.0, -1.2, 0.0]},
]
CUP = {"radius": 0.035, "height": 0.10, "fill_height": 0.07, "mass": 0.05, "friction": 0.5}


def check_payload(p: Payload) -> None:
    """A valid payload and everything the controllers and the twin derive from it: finite."""
    assert_finite(p, "payload")
    assert_finite(p.contacts(), "contacts")
    assert_finite(p.placements(), "placements")
    for lq in p.liquids():
        assert_finite(SloshParams.from_cup(lq.cup), f"slosh of {lq.name}")


def check_obstacle(ob: Obstacle) -> None:
    """A valid obstacle: finite, and so is where it is and how it moves over an hour."""
    assert_finite(ob, "obstacle")
    times = np.array([0.0, 0.3, 1.0, 10.0, 3600.0])
    assert np.all(np.isfinite(ob.positions_at(times)))
    for t in times:
        assert_finite(ob.observed(float(t)), f"observed at {t}")
        assert np.isfinite(ob.distance(np.zeros(3), float(t)))


def _rest_errors(exc: ValidationError, body: object) -> None:
    """The REST handler's answer to ``exc`` is built without an error of its own (a 422 naming
    each field and reason, never a 500); the answer is JSON, so a key of the input that holds a
    newline cannot break it."""
    errors = validation_errors(exc.errors(), body)
    assert errors and all(e.field and e.reason for e in errors)


@FUZZ
@given(mutated(WAITER_PAYLOAD, max_mutations=4))
@example(data=[{**WAITER_PAYLOAD[0], "name": "a\nb", "radius": -1.0}])  # a raw name: two lines
@example(data="cups")  # {"objects": "cups"} was 'Input should be a valid tuple', naming no field
def test_mutated_payloads_validate_or_get_one_line(data) -> None:
    try:
        payload = as_payload(data) if isinstance(data, list) else as_payload({"objects": data})
    except PayloadError as exc:
        assert assert_one_line(exc, PayloadError).startswith(("payload", "objects"))
    else:
        check_payload(payload)


@FUZZ
@given(st.one_of(mutated({"objects": WAITER_PAYLOAD}, max_mutations=4), json_value))
def test_payload_request_bodies_are_a_payload_or_a_422(data) -> None:
    """``PUT /api/payload``: the body's schema (a 422 from its errors), then the payload as a
    whole (a 422 from the one-line check message, turned into a field)."""
    try:
        body = PayloadRequest.model_validate(data)
    except ValidationError as exc:
        _rest_errors(exc, data)
        return
    try:
        payload = body.to_payload()
    except PayloadError as exc:
        message = assert_one_line(exc, PayloadError)
        field, reason = payload_error_field(message, list(body.objects))
        assert field.startswith("objects") and reason
    else:
        check_payload(payload)


@FUZZ
@given(st.one_of(mutated(CUP), json_value))
def test_cup_request_bodies_are_a_cup_or_a_422(data) -> None:
    try:
        cup = CupRequest.model_validate(data)
    except ValidationError as exc:
        _rest_errors(exc, data)
        return
    assert_finite(cup, "cup")
    try:
        check_payload(Payload.from_cup(cup))
    except ValidationError as exc:  # the route turns this into one line (a 422)
        _rest_errors(exc, None)


@FUZZ
@given(mutated(OBSTACLES, max_mutations=4))
@example(data=[{**OBSTACLES[0], "name": "p\nq", "radius": "wide"}])  # a raw name: two lines
def test_mutated_obstacle_lists_parse_or_get_one_line(data) -> None:
    try:
        obstacles = parse_obstacles(data)
    except ObstacleError as exc:
        assert assert_one_line(exc, ObstacleError).startswith("obstacles")
    else:
        for ob in obstacles:
            check_obstacle(ob)


@FUZZ
@given(st.one_of(st.sampled_from(OBSTACLES).flatmap(mutated), json_value))
def test_obstacle_bodies_are_an_obstacle_or_a_422(data) -> None:
    """``POST /api/obstacles`` and ``PUT /api/obstacles/{name}`` take an :class:`Obstacle`."""
    try:
        ob = Obstacle.model_validate(data)
    except ValidationError as exc:
        _rest_errors(exc, data)
    else:
        check_obstacle(ob)
