"""The twin's own commands: reset to the scenario's start; the payload on the tray (and the one-cup
view of it, ``/api/cup``)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body
from pydantic import ValidationError

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.errors import InvalidInputError
from sloshless.app.schemas import (
    WAITER_PAYLOAD,
    CupRequest,
    CupResponse,
    PayloadRequest,
    PayloadResponse,
    ResetResponse,
    payload_error_field,
)
from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Payload, PayloadError
from sloshless.controller.validation import error_message

router = APIRouter(tags=["twin"], dependencies=[AuthDep])

#: OpenAPI examples of ``PUT /api/payload``.
PAYLOAD_EXAMPLES = {
    "waiter": {"summary": "a cup of water, a bottle, an espresso on a saucer",
               "value": {"objects": WAITER_PAYLOAD}},
    "two-cups": {"summary": "two cups of water side by side",
                 "value": {"objects": [
                     {"name": "left", "radius": 0.035, "height": 0.10, "mass": 0.05,
                      "friction": 0.5, "position": [0.0, 0.06], "fill_height": 0.07},
                     {"name": "right", "radius": 0.035, "height": 0.10, "mass": 0.05,
                      "friction": 0.5, "position": [0.0, -0.06], "fill_height": 0.07}]}},
}


@router.post("/reset", response_model=ResetResponse, responses=errors(401, 409, 503))
def reset(runtime: RuntimeDep) -> ResetResponse:
    """Back to the scenario's start (sim bridge only; 409 on a real robot). Cancels goals."""
    return runtime.reset()


@router.put("/payload", response_model=PayloadResponse,
            responses=errors(400, 401, 409, 413, 422, 503))
def put_payload(body: Annotated[PayloadRequest, Body(openapi_examples=PAYLOAD_EXAMPLES)],
                runtime: RuntimeDep) -> PayloadResponse:
    """The objects on the tray, for the twin and the controllers (replaces the whole payload).

    Validated like a scenario's ``payload:``; a bad payload is a 422 naming the object and the
    field (``objects.<i>.<field>: object 'name': why``) and changes nothing. 409 while a goal
    is pending or active.
    """
    try:
        payload = body.to_payload()
    except PayloadError as exc:
        field, reason = payload_error_field(str(exc), list(body.objects))
        raise InvalidInputError(reason, field=field) from None
    return PayloadResponse.of(payload, runtime.set_payload(payload))


@router.get("/payload", response_model=PayloadResponse, responses=errors(401))
def get_payload(runtime: RuntimeDep) -> PayloadResponse:
    """The payload now in use, with where each object stands (tray frame, m)."""
    return PayloadResponse.of(runtime.payload)


def _cup_payload(cup: CupConfig) -> Payload:
    """The one-object payload of ``cup`` at the tray origin.

    Raises:
        InvalidInputError: the cup does not fit on the tray (names ``radius``).
    """
    try:
        return Payload.from_cup(cup)
    except (ValidationError, PayloadError) as exc:
        errs = exc.errors(include_url=False) if isinstance(exc, ValidationError) else []
        msg = error_message(errs[0]) if errs else str(exc)
        field, reason = payload_error_field(msg, [])
        if field.endswith(".position"):  # the cup stands at the origin: it is too wide
            raise InvalidInputError(f"a cup of radius {cup.radius:g} m does not fit on the "
                                    f"tray ({reason.split(': ', 1)[-1]})",
                                    field="radius") from None
        raise InvalidInputError(reason, field=field.removeprefix("objects.0.")) from None


@router.put("/cup", response_model=CupResponse,
            responses=errors(400, 401, 409, 413, 422, 503))
def put_cup(body: CupRequest, runtime: RuntimeDep) -> CupResponse:
    """One cup at the tray's centre, as the whole payload: geometry, fill and friction for the
    twin and the controllers (409 while a goal is pending or active; 422 for a cup too wide for
    the tray)."""
    cup = CupConfig.model_validate(body.model_dump())
    applied = runtime.set_payload(_cup_payload(cup))
    return CupResponse(cup=cup, water_mass_kg=cup.water_mass, freeboard_m=cup.freeboard,
                       applied_to=applied)


@router.get("/cup", response_model=CupResponse, responses=errors(401))
def get_cup(runtime: RuntimeDep) -> CupResponse:
    """The first object of the payload, as a cup."""
    cup = runtime.payload.first_cup()
    return CupResponse(cup=cup, water_mass_kg=cup.water_mass, freeboard_m=cup.freeboard,
                       applied_to=[])
