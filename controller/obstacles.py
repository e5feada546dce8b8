"""Obstacles of the scene: static, walking at constant velocity, or thrown (ballistic).

An obstacle is a ``sphere`` (``radius``), an upright ``cylinder`` (``radius``, ``height``, axis
vertical) or an axis-aligned ``box`` (``size [x, y, z]``). Its ``position`` (m, world) is the
centre of a sphere, and the centre of the *base* (bottom face) of a cylinder or a box, so a pillar
standing on the floor has ``z = 0``.

Motion (world frame, SI units), from ``launch_t`` (s) on; before it the obstacle is at rest at
``position``:

- none: static;
- ``velocity`` (m/s): constant velocity (a person walking);
- ``velocity`` and ``ballistic: true``: thrown, under gravity from ``launch_t`` on, until its
  lowest point reaches the floor (z = 0), where it stays.

:meth:`Obstacle.position_at` is the one definition of where an obstacle is at time ``t``: the twin
moves its bodies with it, the NMPC predicts with it from the obstacle's *observed* state
(:meth:`Obstacle.observed`: position and velocity now, as a motion-capture system would report,
so a ball at rest is not known to be thrown before it is), the service draws it.

Every error is one line naming the obstacle and the field: ``obstacles[i] (name): field: why``
(:class:`ObstacleError`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    ValidationError,
    field_validator,
    model_validator,
)

from sloshless.controller.cup import GRAVITY
from sloshless.controller.validation import format_validation_error, shown_name

#: Obstacle slots of the NMPC (stage parameters): at most this many are avoided at once.
MAX_OBSTACLES = 4
#: Obstacles a scene may list (the NMPC avoids the :data:`MAX_OBSTACLES` nearest).
MAX_SCENE_OBSTACLES = 16

Vec3 = tuple[float, float, float]


class ObstacleError(ValueError):
    """A bad obstacle; the message names the obstacle and the field."""


class ObstacleShape(BaseModel):
    """An obstacle's name and shape, without a place or a motion: what a scenario's obstacle and a
    motion-capture track (``app.settings.TrackedObstacle``) share. The module docstring says
    what the fields mean."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.\-]+$")
    shape: Literal["sphere", "cylinder", "box"]
    radius: PositiveFloat | None = Field(None, le=5.0, description="sphere, cylinder: m")
    height: PositiveFloat | None = Field(None, le=10.0, description="cylinder: m")
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = Field(
        None, description="box: x, y, z extents, m (world axes)")

    @model_validator(mode="after")
    def _shape_fields(self) -> ObstacleShape:
        need = {"sphere": ("radius",), "cylinder": ("radius", "height"), "box": ("size",)}
        for f in ("radius", "height", "size"):
            if f in need[self.shape] and getattr(self, f) is None:
                raise ValueError(f"{f}: a {self.shape} needs {' and '.join(need[self.shape])}")
            if f not in need[self.shape] and getattr(self, f) is not None:
                raise ValueError(f"{f}: not a field of a {self.shape} (it has "
                                 f"{' and '.join(need[self.shape])})")
        return self

    def shape_fields(self) -> dict[str, Any]:
        """``name``, ``shape`` and the shape's own fields, as :class:`Obstacle` takes them."""
        return {f: getattr(self, f) for f in ("name", "shape", "radius", "height", "size")
                if getattr(self, f) is not None}


class Obstacle(ObstacleShape):
    """One obstacle (module docstring). Frozen: a moved obstacle is a new one."""

    position: Vec3 = Field(
        description="m, world: a sphere's centre; the centre of a cylinder's or box's base")
    velocity: Vec3 | None = Field(
        None, description="m/s, world, from launch_t on; None: static")
    ballistic: bool = Field(False, description="under gravity from launch_t on (a thrown ball)")
    launch_t: float = Field(0.0, ge=0.0, le=3600.0,
                            description="s: when the motion starts (at rest at position before)")

    @field_validator("position")
    @classmethod
    def _within_reason(cls, v: Vec3) -> Vec3:
        if max(abs(v[0]), abs(v[1])) > 100.0 or not -1e-9 <= v[2] <= 20.0:
            raise ValueError("must have |x|, |y| <= 100 m and 0 <= z <= 20 m")
        return v

    @field_validator("velocity")
    @classmethod
    def _speed(cls, v: Vec3 | None) -> Vec3 | None:
        if v is not None and math.sqrt(sum(c * c for c in v)) > 30.0:
            raise ValueError("speed above 30 m/s")
        return v

    @model_validator(mode="after")
    def _motion_fields(self) -> Obstacle:
        if self.ballistic and self.velocity is None:
            raise ValueError("ballistic: a thrown obstacle needs its launch velocity")
        if self.position[2] < self.bottom_offset - 1e-9:
            raise ValueError("position: below the floor (a sphere's centre must be at least its "
                             "radius above z = 0)")
        return self

    # ------------------------------------------------------------------ geometry
    @property
    def bottom_offset(self) -> float:
        """How far the lowest point lies below ``position``, m."""
        return float(self.radius) if self.shape == "sphere" else 0.0

    @property
    def half_height(self) -> float:
        """Half the vertical extent, m."""
        if self.shape == "sphere":
            return float(self.radius)
        return float(self.height) / 2 if self.shape == "cylinder" else self.size[2] / 2

    @property
    def centre_offset(self) -> np.ndarray:
        """From ``position`` to the geometric centre, m (world)."""
        return np.array([0.0, 0.0, 0.0 if self.shape == "sphere" else self.half_height])

    @property
    def moving(self) -> bool:
        """Has a velocity (walks or is thrown)."""
        return self.velocity is not None and any(v != 0.0 for v in self.velocity)

    # ------------------------------------------------------------------ motion
    def landing_time(self) -> float:
        """When a ballistic obstacle's lowest point reaches the floor, s (``inf`` otherwise)."""
        if not self.ballistic:
            return math.inf
        h = self.position[2] - self.bottom_offset  # height of the lowest point, >= 0
        vz = self.velocity[2]
        tau = (vz + math.sqrt(vz * vz + 2.0 * GRAVITY * max(h, 0.0))) / GRAVITY
        return self.launch_t + tau

    def _tau(self, t: float) -> float:
        return min(max(float(t) - self.launch_t, 0.0), self.landing_time() - self.launch_t)

    def position_at(self, t: float) -> np.ndarray:
        """``position`` at time ``t`` (s): the one definition twin, NMPC and page use."""
        p = np.asarray(self.position, dtype=float)
        if self.velocity is None:
            return p.copy()
        tau = self._tau(t)
        p = p + np.asarray(self.velocity, dtype=float) * tau
        if self.ballistic:
            p[2] -= 0.5 * GRAVITY * tau * tau
            p[2] = max(p[2], self.bottom_offset)
        return p

    def velocity_at(self, t: float) -> np.ndarray:
        """Velocity at time ``t`` (s), m/s (world)."""
        if self.velocity is None or t < self.launch_t or t >= self.landing_time():
            return np.zeros(3)
        v = np.asarray(self.velocity, dtype=float).copy()
        if self.ballistic:
            v[2] -= GRAVITY * (float(t) - self.launch_t)
        return v

    def positions_at(self, times: Sequence[float] | np.ndarray) -> np.ndarray:
        """``position`` at each time, ``(len(times), 3)``, m (:meth:`position_at`, vectorised)."""
        times = np.asarray(times, dtype=float).reshape(-1)
        p = np.tile(np.asarray(self.position, dtype=float), (times.size, 1))
        if self.velocity is None:
            return p
        tau = np.clip(times - self.launch_t, 0.0, self.landing_time() - self.launch_t)
        p += tau[:, None] * np.asarray(self.velocity, dtype=float)
        if self.ballistic:
            p[:, 2] = np.maximum(p[:, 2] - 0.5 * GRAVITY * tau * tau, self.bottom_offset)
        return p

    def swept_capsules(self, times: Sequence[float] | np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """``(centres (n, 3), capsules (n, 3))``: for each of the sorted ``times`` (s), the
        capsule (:meth:`capsule`'s form) that holds the obstacle over the whole interval to the
        next time (the last: at its time), centred at the chord's midpoint (m, world). A ball in
        flight covers its chord horizontally (``rho``) and vertically (``half_height``, with the
        parabola's sag ``g h^2 / 8``), rounded by its radius: a fast ball cannot pass between
        two of a plan's nodes unseen. A static obstacle's is :meth:`capsule` at its place."""
        times = np.asarray(times, dtype=float).reshape(-1)
        h = np.append(np.diff(times), 0.0)
        p0, p1 = self.positions_at(times), self.positions_at(times + h)
        centres = 0.5 * (p0 + p1) + self.centre_offset
        rho0, half0, rounding = self.capsule()
        chord = p1 - p0
        sag = GRAVITY * h * h / 8.0 if self.ballistic else np.zeros_like(h)
        capsules = np.column_stack([
            rho0 + 0.5 * np.hypot(chord[:, 0], chord[:, 1]),
            half0 + 0.5 * np.abs(chord[:, 2]) + sag, np.full(times.size, rounding)])
        return centres, capsules

    def in_flight(self, t: float) -> bool:
        """A ballistic obstacle between its launch and its landing."""
        return self.ballistic and self.launch_t <= t < self.landing_time()

    def observed(self, t: float) -> Obstacle:
        """What a tracker reports at ``t`` (s): the obstacle where it is now, moving on with
        its velocity now from ``t`` (ballistic only while in flight). A ball still at rest is a
        static obstacle; once thrown, its path follows from its position and velocity."""
        v = self.velocity_at(t)
        moving = bool(np.any(v != 0.0))
        return self.model_copy(update={
            "position": tuple(float(c) for c in self.position_at(t)),
            "velocity": tuple(float(c) for c in v) if moving else None,
            "ballistic": self.in_flight(t) and moving, "launch_t": max(float(t), 0.0)})

    def rebased(self, dt: float) -> Obstacle:
        """The same motion on a clock that reads ``dt`` s less (a clock restarted at ``dt``):
        ``rebased(dt).position_at(t) == position_at(t + dt)`` for every ``t >= 0``. A motion
        still to start keeps its delay; one under way goes on from where it is at ``dt`` (a
        ball in flight flies on, a landed one lies where it landed, a walker walks on)."""
        dt = float(dt)
        if self.velocity is None:
            return self.model_copy(update={"launch_t": 0.0})
        if self.launch_t >= dt:
            return self.model_copy(update={"launch_t": self.launch_t - dt})
        return self.observed(dt).model_copy(update={"launch_t": 0.0})

    def moved_to(self, position: Sequence[float]) -> Obstacle:
        """The same obstacle at ``position`` (m), validated."""
        return Obstacle.model_validate({**self.model_dump(), "position": tuple(position)})

    # ------------------------------------------------------------------ distance
    def distance(self, p: np.ndarray, t: float = 0.0) -> float:
        """Signed distance from the point ``p`` (m, world) to the obstacle's surface at ``t``,
        m (negative inside)."""
        c = self.position_at(t) + self.centre_offset
        d = np.asarray(p, dtype=float) - c
        if self.shape == "sphere":
            return float(np.linalg.norm(d)) - float(self.radius)
        if self.shape == "cylinder":
            a = math.hypot(d[0], d[1]) - float(self.radius)
            b = abs(d[2]) - self.half_height
        else:
            h = np.asarray(self.size, dtype=float) / 2
            q = np.abs(d) - h
            outside = float(np.linalg.norm(np.maximum(q, 0.0)))
            return outside + min(float(np.max(q)), 0.0)
        outside = math.hypot(max(a, 0.0), max(b, 0.0))
        return outside + min(max(a, b), 0.0)

    def contains(self, p: np.ndarray, t: float = 0.0) -> bool:
        """Whether the point ``p`` (m, world) is inside the obstacle at ``t``."""
        return self.distance(p, t) < 0.0

    def capsule(self) -> tuple[float, float, float]:
        """``(rho, half_height, rounding)`` of the NMPC's model of the obstacle: the points within
        ``rounding`` of a vertical disc of radius ``rho`` stretched over ``+-half_height`` about
        the centre. A sphere is ``(0, 0, r)``, a cylinder ``(r, h/2, 0)``; a box is modelled by the
        cylinder around it (radius the half diagonal of its footprint: conservative)."""
        if self.shape == "sphere":
            return 0.0, 0.0, float(self.radius)
        if self.shape == "cylinder":
            return float(self.radius), self.half_height, 0.0
        return 0.5 * math.hypot(self.size[0], self.size[1]), self.half_height, 0.0


def _label(i: int, item: Any) -> str:
    name = item.get("name") if isinstance(item, dict) else getattr(item, "name", None)
    return f"obstacles[{i}]" + (f" ({shown_name(name)})" if isinstance(name, str) else "")


def parse_obstacles(data: Any) -> tuple[Obstacle, ...]:
    """Validate a list of obstacles (dicts or :class:`Obstacle`); names must be unique.

    Raises:
        ObstacleError: one line, ``obstacles[i] (name): field: why``.
    """
    if data is None:
        return ()
    if not isinstance(data, list | tuple):
        raise ObstacleError("obstacles: expected a list of obstacles")
    if len(data) > MAX_SCENE_OBSTACLES:
        raise ObstacleError(f"obstacles: at most {MAX_SCENE_OBSTACLES}, got {len(data)}")
    out: list[Obstacle] = []
    for i, item in enumerate(data):
        try:
            ob = item if isinstance(item, Obstacle) else Obstacle.model_validate(item)
        except ValidationError as exc:
            why = format_validation_error(exc, indices=False, unknown_field=True, more=False)
            raise ObstacleError(f"{_label(i, item)}: {why}") from None
        if any(o.name == ob.name for o in out):
            raise ObstacleError(f"{_label(i, item)}: name: duplicate obstacle name")
        out.append(ob)
    return tuple(out)


def check_goals(obstacles: Sequence[Obstacle], goals: Sequence[Sequence[float]],
                clearance: float = 0.0) -> None:
    """Refuse a goal (tray origin, m, world) inside (or within ``clearance`` m of) a static
    obstacle.

    Raises:
        ObstacleError: ``obstacles[i] (name): position: goal j ... lies inside it``.
    """
    for i, ob in enumerate(obstacles):
        if ob.moving:
            continue
        for j, g in enumerate(goals):
            d = ob.distance(np.asarray(g, dtype=float))
            if d < clearance:
                where = "inside it" if d < 0 else f"{d:.3f} m from it"
                raise ObstacleError(f"{_label(i, ob)}: position: goal {j} at "
                                    f"{[round(float(c), 3) for c in g]} lies {where}")
