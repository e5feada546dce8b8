"""The bases of every REST body and frame: strict requests, plain responses, the error body, and
the number types they share (SI units; quaternions ``[w, x, y, z]``)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

Num = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Vec3 = Annotated[list[Num], Field(min_length=3, max_length=3)]
Quat = Annotated[list[float], Field(min_length=4, max_length=4, description="[w, x, y, z]")]
Seconds = Annotated[float, Field(strict=True, gt=0.0, le=3600.0, allow_inf_nan=False)]
#: One value per arm joint of the robot the service drives, root to tip (GET /api/robot names
#: them); at most :data:`MAX_ARM_JOINTS`.
MAX_ARM_JOINTS = 20
Joints = Annotated[list[float], Field(min_length=1, max_length=MAX_ARM_JOINTS)]



class Request(BaseModel):
    """Base of request bodies: unknown fields and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Response(BaseModel):
    """Base of response bodies and frames."""

    model_config = ConfigDict(extra="forbid")


class FieldError(Response):
    """One rejected input."""

    field: str = Field(description="dotted path of the field, e.g. 'position.2'")
    reason: str


class ErrorResponse(Response):
    """Body of every 4xx/5xx answer."""

    detail: str = Field(description="human-readable summary naming the field and the reason")
    errors: list[FieldError] = Field(default_factory=list)


