"""The twin and what it carries: reset, the cup and the payload (``/api/reset``, ``/api/cup``,
``/api/payload``), with the payload's one-line errors naming the object and the field."""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import ConfigDict, Field, ValidationError, model_validator

from sloshless.app.schemas.base import (
    Request,
    Response,
)
from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import MAX_OBJECTS, Payload, PayloadError, PayloadObject
from sloshless.controller.validation import error_message


class ResetResponse(Response):
    """``POST /api/reset``: the twin is back at the scenario's start."""

    t: float
    base_pose: list[float] = Field(description="(x, y, yaw), m, m, rad")
    q: list[float] = Field(description="arm joint angles, rad")
    canceled: list[str] = Field(default_factory=list, description="ids of goals canceled")
    obstacles_removed: list[str] = Field(
        default_factory=list, description="obstacles added while running that the robot, back "
        "at its start, would be inside (removed)")


class CupRequest(CupConfig):
    """``PUT /api/cup``: the cup for the twin and the controllers (see ``CupConfig``).

    Strict like every request: numbers must be JSON numbers (``"0.04"`` and ``true`` are
    errors). Fields left out take ``CupConfig``'s defaults, not the current cup's values
    (``PUT`` replaces the whole cup).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class CupResponse(Response):
    """The cup now in use, with derived quantities."""

    cup: CupConfig
    water_mass_kg: float
    freeboard_m: float = Field(description="rim above the calm surface, m")
    applied_to: list[str] = Field(description="what took the new cup: bridge, controllers")


#: The waiter payload: a cup of water, a bottle, an espresso cup of water on a saucer (the
#: example of ``PUT /api/payload``; the payload of ``sims/scenarios/waiter.yaml``, a test keeps
#: the two equal). Positions in the support's top-face frame, m.
WAITER_PAYLOAD: list[dict[str, Any]] = [
    {"name": "left", "shape": "cylinder", "radius": 0.035, "height": 0.10, "mass": 0.05,
     "friction": 0.5, "position": [-0.09, 0.06], "fill_height": 0.07},
    {"name": "bottle", "shape": "cylinder", "radius": 0.035, "height": 0.255, "mass": 0.827,
     "friction": 0.26, "position": [-0.09, -0.06]},
    {"name": "saucer", "shape": "cylinder", "radius": 0.065, "height": 0.012, "mass": 0.15,
     "friction": 0.4, "position": [0.065, 0.0]},
    {"name": "espresso", "shape": "cylinder", "radius": 0.03, "height": 0.07, "mass": 0.08,
     "friction": 0.35, "on": "saucer", "position": [0.0, 0.0], "fill_height": 0.045},
]

_NUMBER_FIELDS = ("radius", "height", "mass", "com_height", "friction", "fill_height",
                  "damping_ratio")
_CHECK_MESSAGE = re.compile(r"^payload\[(\d+)\] \(([^)]*)\): (\w+): (.*)$", re.S)
_FIELD_MESSAGE = re.compile(r"^(\w+): (.*)$", re.S)


class PayloadObjectRequest(PayloadObject):
    """One object of ``PUT /api/payload`` (see :class:`controller.payload.PayloadObject`).

    Strict like every request: numbers must be JSON numbers (``"0.04"`` and ``true`` are
    errors), ``position`` two of them, ``size`` three.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              populate_by_name=True)

    @model_validator(mode="before")
    @classmethod
    def _json_numbers(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        for key in _NUMBER_FIELDS:
            v = data.get(key)
            if isinstance(v, bool | str):
                raise ValueError(f"{key}: must be a JSON number, not {type(v).__name__}")
        for key in ("position", "size"):
            v = data.get(key)
            if v is not None and not isinstance(v, list):
                raise ValueError(f"{key}: must be an array of numbers")
            if isinstance(v, list) and any(isinstance(x, bool | str) or x is None for x in v):
                raise ValueError(f"{key}: must be an array of JSON numbers")
        return data


def _named(objects: list[Any], i: int) -> str:
    """``'name'`` of the ``i``-th raw object, if it has one."""
    o = objects[i] if 0 <= i < len(objects) else None
    name = o.get("name") if isinstance(o, dict) else getattr(o, "name", None)
    return f"{name!r}" if isinstance(name, str) and name else f"#{i}"


def payload_error_field(message: str, objects: list[Any]) -> tuple[str, str]:
    """``(field, reason)`` of a payload-wide check's message (``payload[i] (name): field: why``):
    field ``objects.<i>.<field>``, reason ``object 'name': why``."""
    m = _CHECK_MESSAGE.match(message)
    if m is None:
        return "objects", message
    i, name, field, why = int(m[1]), m[2], m[3], m[4]
    return f"objects.{i}.{field}", f"object {name!r}: {why}"


def object_error_field(loc: list[Any], reason: str, objects: list[Any]) -> tuple[str, str]:
    """``(field, reason)`` of a validation error inside ``objects.<i>``: the reason names the
    object, and an object-level message ``field: why`` moves the field into the path."""
    i = loc[1] if len(loc) > 1 and isinstance(loc[1], int) else None
    if i is None:
        return ".".join(str(p) for p in loc), reason
    path = [str(p) for p in loc]
    if len(loc) == 2:
        m = _FIELD_MESSAGE.match(reason)
        if m is not None and m[1] in PayloadObject.model_fields:
            path.append(m[1])
            reason = m[2]
    return ".".join(path), f"object {_named(objects, i)}: {reason}"


class PayloadRequest(Request):
    """``PUT /api/payload``: the objects on the tray, replacing the whole payload.

    The same validation as a scenario's ``payload:`` (:class:`controller.payload.Payload`):
    each object's fields, then the payload as a whole (unique names, ``on`` naming an object
    that exists and is no container of water, no cycles, every base within its support's top,
    on the tray, no overlaps). A plain list of objects is accepted too.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              json_schema_extra={"examples": [{"objects": WAITER_PAYLOAD}]})

    objects: list[PayloadObjectRequest] = Field(min_length=1, max_length=MAX_OBJECTS,
                                                description="the objects, bottom of a stack "
                                                "first or not: ``on`` names the support")

    @model_validator(mode="before")
    @classmethod
    def _from_list(cls, data: Any) -> Any:
        return {"objects": data} if isinstance(data, list) else data

    def to_payload(self) -> Payload:
        """The payload, validated as a whole.

        Raises:
            PayloadError: ``"payload[i] (name): field: why"``, the first problem (the route
                turns it into the field ``objects.<i>.<field>`` with :func:`payload_error_field`).
        """
        try:
            return Payload(objects=tuple(PayloadObject.model_validate(o.model_dump())
                                         for o in self.objects))
        except ValidationError as exc:
            raise PayloadError(error_message(exc.errors(include_url=False)[0])) from None


class ObjectInfo(Response):
    """One object of the payload with where it stands and what it holds."""

    name: str
    shape: Literal["cylinder", "box"]
    support: str = Field(description="what it stands on: 'tray' or another object's name")
    base_tray: list[float] = Field(description="base centre in the tray frame, m")
    liquid: bool = Field(description="holds water")
    water_mass_kg: float
    freeboard_m: float | None = Field(None, description="rim above the calm water, m (liquids)")


class PayloadResponse(Response):
    """``GET`` / ``PUT /api/payload``: the payload now in use."""

    objects: list[PayloadObject]
    placements: list[ObjectInfo]
    total_mass_kg: float = Field(description="all objects and water, kg")
    applied_to: list[str] = Field(default_factory=list,
                                  description="what took the new payload (PUT): bridge, "
                                  "controllers, telemetry")

    @classmethod
    def of(cls, payload: Payload, applied_to: list[str] | None = None) -> PayloadResponse:
        places = payload.placements()
        info = [ObjectInfo(name=o.name, shape=o.shape, support=o.on or "tray",
                           base_tray=[float(v) for v in places[i]], liquid=o.liquid,
                           water_mass_kg=o.water_mass,
                           freeboard_m=o.freeboard if o.liquid else None)
                for i, o in enumerate(payload.objects)]
        return cls(objects=list(payload.objects), placements=info,
                   total_mass_kg=payload.total_mass, applied_to=applied_to or [])


