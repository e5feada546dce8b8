"""The payload: the objects standing free on the tray (cups of water, a bottle, a stack).

An object is an upright cylinder (cup, glass, bottle, saucer) or a box. It stands on its
*support*: the tray, or the object named by ``on`` (a stack). Its ``position`` is the ``(x, y)``
of the centre of its base in the support's top-face frame: the tray frame (origin at the centre of
the tray's top surface, z its normal) or, for ``on: other``, the frame at the centre of the other
object's top face, axes parallel to the tray's. Objects are never yawed against the tray.

An object with ``fill_height`` holds water (a *liquid*): it is a thin-walled open container of
inner radius ``radius`` and height ``height`` (as :class:`controller.cup.CupConfig`), with its own
slosh pendulum. A cylinder without water is a solid cylinder, a box a solid box; either may state
its centre-of-mass height ``com_height`` (above its base) if it is not at half its height.

``friction`` is the Coulomb coefficient of the object's contact with its support. A scene may
scale the friction of every contact with the tray (a slippery tray,
:meth:`Payload.with_tray_friction`).

Everything the controllers and the twin need follows from here, once:

- :meth:`Payload.placements`: each object's base centre in the tray frame, m;
- :meth:`Payload.contacts`: for every object, the rigid assembly it carries (itself and what is
  stacked on it) and its footprint on its support: the no-lift / no-slip / no-tip conditions of
  that contact (:func:`controller.nonprehensile.support_margins`);
- :meth:`Payload.liquids`: the containers with water, each a :class:`CupConfig` at a place.

SI units; frames as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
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

from sloshless.controller.cup import WATER_DENSITY, CupConfig
from sloshless.controller.robot_config import default_robot_config
from sloshless.controller.slosh import SloshParams
from sloshless.controller.validation import error_message, error_path, shown_name

MAX_OBJECTS = 8
_EPS = 1e-9


class PayloadError(ValueError):
    """A payload that cannot stand on the tray; the message names the object and the field."""


class PayloadObject(BaseModel):
    """One object on the tray (or on another object).

    Cylinder: ``radius`` and ``height``. Box: ``size`` ``[x, y, z]``. Positions in the support's
    top-face frame (module docstring), m.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False,
                              populate_by_name=True)

    name: str = Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_.\-]+$")
    shape: Literal["cylinder", "box"] = "cylinder"
    radius: PositiveFloat | None = Field(
        None, ge=0.005, le=0.2, description="cylinder: radius, m (inner radius of a container)"
    )
    height: PositiveFloat | None = Field(None, le=0.5, description="cylinder: height, m")
    size: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = Field(
        None, description="box: x, y, z extents, m (tray axes)"
    )
    mass: PositiveFloat = Field(le=5.0, description="kg (a container: empty, without its water)")
    com_height: PositiveFloat | None = Field(
        None, description="centre of mass above the base (without water), m; None: half height"
    )
    friction: PositiveFloat = Field(le=2.0, description="friction coefficient with the support")
    position: tuple[float, float] = Field(
        (0.0, 0.0), description="x, y of the base centre in the support's top-face frame, m"
    )
    on: str | None = Field(None, description="the object it stands on; None: the tray")
    fill_height: float | None = Field(
        None, ge=0.0, description="water depth at rest, m (cylinders only): it holds water"
    )
    damping_ratio: float | None = Field(
        None, gt=0.0, lt=1.0, description="slosh damping ratio; None: the viscous estimate"
    )

    @field_validator("position")
    @classmethod
    def _finite_small(cls, v: tuple[float, float]) -> tuple[float, float]:
        if max(abs(v[0]), abs(v[1])) > 1.0:
            raise ValueError("position must be within 1 m of its support's centre")
        return v

    @model_validator(mode="after")
    def _shape_fields(self) -> PayloadObject:
        if self.shape == "cylinder":
            if self.radius is None or self.height is None:
                raise ValueError("a cylinder needs radius and height")
            if self.size is not None:
                raise ValueError("size is for boxes; a cylinder has radius and height")
        else:
            if self.size is None:
                raise ValueError("a box needs size [x, y, z]")
            if self.radius is not None or self.height is not None:
                raise ValueError("a box has size [x, y, z], not radius or height")
            if self.fill_height is not None:
                raise ValueError("fill_height: only cylinders hold water")
        if self.fill_height is not None and self.fill_height >= self.height_m:
            raise ValueError(f"fill_height: water at {self.fill_height:g} m is above the rim "
                             f"(height {self.height_m:g} m)")
        if self.com_height is not None and self.com_height >= self.height_m:
            raise ValueError("com_height must be below the object's height")
        if self.damping_ratio is not None and self.fill_height is None:
            raise ValueError("damping_ratio is for objects that hold water (fill_height)")
        return self

    # ------------------------------------------------------------------ geometry and mass
    @property
    def height_m(self) -> float:
        """Height of the object, m."""
        return float(self.height if self.shape == "cylinder" else self.size[2])

    @property
    def half_extents(self) -> tuple[float, float]:
        """Half extents of the footprint's bounding box, m."""
        if self.shape == "cylinder":
            return float(self.radius), float(self.radius)
        return self.size[0] / 2, self.size[1] / 2

    @property
    def liquid(self) -> bool:
        """Holds water (``fill_height`` given and above zero)."""
        return self.fill_height is not None and self.fill_height > 0

    @property
    def water_mass(self) -> float:
        """kg."""
        return WATER_DENSITY * math.pi * self.radius**2 * self.fill_height if self.liquid else 0.0

    @property
    def total_mass(self) -> float:
        """Object plus water, kg."""
        return self.mass + self.water_mass

    @property
    def freeboard(self) -> float:
        """Rim above the calm water, m (liquids)."""
        return self.height_m - (self.fill_height or 0.0)

    @property
    def own_com_height(self) -> float:
        """Centre of mass of the object alone (no water) above its base, m."""
        return float(self.com_height if self.com_height is not None else self.height_m / 2)

    @property
    def com_height_total(self) -> float:
        """Centre of mass of object and calm water above the base, m."""
        m, mw = self.mass, self.water_mass
        return (m * self.own_com_height + mw * (self.fill_height or 0.0) / 2) / (m + mw)

    def inertia(self) -> np.ndarray:
        """Inertia of object + calm water (rigid) about their centre of mass, tray axes, kg m^2."""
        hc, m = self.com_height_total, self.mass
        if self.shape == "box":
            x, y, z = self.size
            ixx, iyy = m * (y * y + z * z) / 12, m * (x * x + z * z) / 12
            izz = m * (x * x + y * y) / 12
            d = self.own_com_height - hc
            return np.diag([ixx + m * d * d, iyy + m * d * d, izz])
        R, H = float(self.radius), float(self.height)
        if self.fill_height is not None:  # a container: thin wall, water a solid cylinder
            ixx = m * (R**2 / 2 + H**2 / 12) + m * (self.own_com_height - hc) ** 2
            izz = m * R**2
            mw, hf = self.water_mass, float(self.fill_height)
            ixx += mw * (R**2 / 4 + hf**2 / 12) + mw * (hf / 2 - hc) ** 2
            izz += mw * R**2 / 2
            return np.diag([ixx, ixx, izz])
        ixx = m * (3 * R**2 + H**2) / 12 + m * (self.own_com_height - hc) ** 2
        return np.diag([ixx, ixx, m * R**2 / 2])

    def as_cup(self) -> CupConfig:
        """The container as a :class:`CupConfig` (for the slosh model). Cylinders only."""
        if self.shape != "cylinder":
            raise PayloadError(f"payload object {self.name!r}: a box is not a cup")
        return CupConfig(radius=self.radius, height=self.height,
                         fill_height=self.fill_height or 0.0, mass=self.mass,
                         friction=self.friction, damping_ratio=self.damping_ratio)

    def footprint_contains(self, other: PayloadObject, offset: tuple[float, float]) -> bool:
        """Whether ``other``'s footprint, centred at ``offset`` from this object's centre, lies
        within this object's top face."""
        ox, oy = offset
        if self.shape == "cylinder":
            if other.shape == "cylinder":
                return math.hypot(ox, oy) + other.radius <= self.radius + _EPS
            hx, hy = other.half_extents
            return all(math.hypot(ox + sx * hx, oy + sy * hy) <= self.radius + _EPS
                       for sx in (-1, 1) for sy in (-1, 1))
        hx, hy = self.half_extents
        ex, ey = other.half_extents
        return abs(ox) + ex <= hx + _EPS and abs(oy) + ey <= hy + _EPS


def _footprints_overlap(a: PayloadObject, pa: np.ndarray, b: PayloadObject, pb: np.ndarray
                        ) -> bool:
    """Whether the xy footprints of ``a`` at ``pa`` and ``b`` at ``pb`` overlap (touching is not
    overlapping)."""
    d = pb[:2] - pa[:2]
    if a.shape == "cylinder" and b.shape == "cylinder":
        return float(np.hypot(*d)) < a.radius + b.radius - 1e-6
    if a.shape == "box" and b.shape == "box":
        (ax, ay), (bx, by) = a.half_extents, b.half_extents
        return abs(d[0]) < ax + bx - 1e-6 and abs(d[1]) < ay + by - 1e-6
    box, circ, c = (a, b, d) if a.shape == "box" else (b, a, -d)
    hx, hy = box.half_extents
    nearest = np.array([np.clip(c[0], -hx, hx), np.clip(c[1], -hy, hy)])
    return float(np.hypot(*(c - nearest))) < circ.radius - 1e-6


@dataclass(frozen=True)
class Contact:
    """One support contact: object ``name`` (with everything stacked on it, rigidly) standing on
    its support. Tray frame, SI units.

    Attributes:
        name: the object whose base is the contact.
        support: the support's name, or ``"tray"``.
        friction: Coulomb coefficient of the contact.
        mass: mass of the assembly (the object, its water and all stacked on it), kg.
        com: the assembly's centre of mass, water at rest, tray frame (3), m.
        inertia: the assembly's inertia about ``com``, tray axes (3, 3), kg m^2.
        base: centre of the contact area (the object's base centre), tray frame (3), m.
        footprint: ``("circle", r)`` or ``("rect", half_x, half_y)``, m.
        liquids: indices into :meth:`Payload.liquids` of the containers in the assembly.
    """

    name: str
    support: str
    friction: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    base: np.ndarray
    footprint: tuple
    liquids: tuple[int, ...]

    @property
    def torsion_radius(self) -> float:
        """Torsional friction lever of a uniformly loaded footprint (``tau_max = mu N k``), m:
        ``2 r / 3`` for a disc (Howe & Cutkosky 1996), that of the inscribed disc for a
        rectangle (conservative)."""
        if self.footprint[0] == "circle":
            return 2.0 * self.footprint[1] / 3.0
        return 2.0 * min(self.footprint[1], self.footprint[2]) / 3.0


@dataclass(frozen=True)
class Liquid:
    """A container with water.

    Attributes:
        index: position in :meth:`Payload.liquids`.
        name: the object's name.
        cup: the container as a :class:`CupConfig` (radius, height, fill, damping).
        base: its base centre (the cup frame's origin), tray frame (3), m.
        object_index: index of the object in the payload.
    """

    index: int
    name: str
    cup: CupConfig
    base: np.ndarray
    object_index: int


class Payload(BaseModel):
    """The objects on the tray. Validates as a whole (module docstring); accepts a plain list.

    Raises (on validation):
        ValueError: one line naming the object and the field: duplicate names, ``on`` naming a
            missing object, itself, or making a cycle, an object on a container of water, an
            object not within its support's top face or off the tray, overlapping objects.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    objects: tuple[PayloadObject, ...] = Field(min_length=1, max_length=MAX_OBJECTS)

    @model_validator(mode="wrap")
    @classmethod
    def _one_line_naming_the_object(cls, data: Any, handler: Any) -> Payload:
        """Accept a plain list; turn the first error inside an object into one line naming the
        object and the field (``payload[i] (name): field: why``)."""
        if isinstance(data, list | tuple):
            data = {"objects": data}
        try:
            return handler(data)
        except ValidationError as exc:
            err = exc.errors(include_url=False)[0]
            loc = err["loc"]
            if len(loc) < 2 or loc[0] != "objects" or not isinstance(loc[1], int):
                raise
            i = loc[1]
            raw = data.get("objects") if isinstance(data, dict) else None
            item = raw[i] if isinstance(raw, list | tuple) and i < len(raw) else None
            name = item.get("name") if isinstance(item, dict) else None
            who = f"payload[{i}]" + (f" ({shown_name(name)})" if isinstance(name, str) else "")
            msg = error_message(err, unknown_field=True)
            field = error_path(loc[2:])
            raise PayloadError(f"{who}: {field + ': ' if field else ''}{msg}") from None

    @model_validator(mode="after")
    def _consistent(self) -> Payload:
        size = default_robot_config().tray.size  # the shipped tray; Payload.check takes another
        self.check((size[0], size[1]))
        return self

    def check(self, tray_xy: tuple[float, float]) -> None:
        """Validate the payload on a tray of footprint ``tray_xy`` (L x W, m).

        Raises:
            PayloadError: the first problem, naming the object and the field.
        """
        names: dict[str, int] = {}
        for i, o in enumerate(self.objects):
            if o.name in names:
                raise PayloadError(f"payload[{i}] ({o.name}): name: duplicate object name")
            if o.name == "tray":
                raise PayloadError(f"payload[{i}] ({o.name}): name: 'tray' is reserved")
            names[o.name] = i
        for i, o in enumerate(self.objects):
            if o.on == o.name:
                raise PayloadError(f"payload[{i}] ({o.name}): on: an object cannot stand on itself")
            if o.on is not None and o.on not in names:
                raise PayloadError(f"payload[{i}] ({o.name}): on: no object named {o.on!r}")
        for i, o in enumerate(self.objects):
            if o.on is None:
                continue
            seen, cur = {o.name}, o
            while cur.on is not None:
                if cur.on in seen:
                    raise PayloadError(f"payload[{i}] ({o.name}): on: the stack makes a cycle "
                                       f"through {cur.on!r}")
                seen.add(cur.on)
                cur = self.objects[names[cur.on]]
            sup = self.objects[names[o.on]]
            if sup.fill_height is not None:
                raise PayloadError(f"payload[{i}] ({o.name}): on: {o.on!r} is an open container "
                                   "(it holds water); nothing can stand on it")
            if not sup.footprint_contains(o, o.position):
                raise PayloadError(f"payload[{i}] ({o.name}): position: the base is not within "
                                   f"the top of {o.on!r}")
        half = (tray_xy[0] / 2, tray_xy[1] / 2)
        places = self.placements()
        for i, o in enumerate(self.objects):
            if o.on is None:
                hx, hy = o.half_extents
                x, y = o.position
                inside = abs(x) + hx <= half[0] + _EPS and abs(y) + hy <= half[1] + _EPS
                if not inside:
                    raise PayloadError(
                        f"payload[{i}] ({o.name}): position: off the tray ({o.position[0]:g}, "
                        f"{o.position[1]:g}) m with half extents ({hx:g}, {hy:g}) m on the "
                        f"{tray_xy[0]:g} x {tray_xy[1]:g} m tray")
        for i, a in enumerate(self.objects):
            for j in range(i + 1, len(self.objects)):
                b = self.objects[j]
                za, zb = places[i][2], places[j][2]
                if min(za + a.height_m, zb + b.height_m) - max(za, zb) <= 1e-6:
                    continue  # one above the other
                if _footprints_overlap(a, places[i], b, places[j]):
                    raise PayloadError(f"payload[{j}] ({b.name}): position: overlaps "
                                       f"{a.name!r}")
        for i, o in enumerate(self.objects):
            if o.liquid:  # the water must be one the slosh model can describe
                try:
                    SloshParams.from_cup(o.as_cup())
                except ValueError as exc:
                    msg = str(exc).removeprefix("cup.")
                    field, _, why = msg.partition(": ") if ": " in msg else ("damping_ratio", "",
                                                                             msg)
                    raise PayloadError(f"payload[{i}] ({o.name}): {field}: {why}") from None

    # ------------------------------------------------------------------ derived
    @classmethod
    def from_cup(cls, cup: CupConfig, name: str = "cup",
                 position: tuple[float, float] = (0.0, 0.0)) -> Payload:
        """The one-object payload of the old ``cup:`` key: ``cup`` at ``position`` on the tray."""
        return cls(objects=(PayloadObject(
            name=name, shape="cylinder", radius=cup.radius, height=cup.height, mass=cup.mass,
            friction=cup.friction, position=position, fill_height=cup.fill_height,
            damping_ratio=cup.damping_ratio if cup.fill_height > 0 else None),))

    def index(self, name: str) -> int:
        """Index of the object called ``name``.

        Raises:
            KeyError: no such object.
        """
        for i, o in enumerate(self.objects):
            if o.name == name:
                return i
        raise KeyError(name)

    @property
    def names(self) -> list[str]:
        return [o.name for o in self.objects]

    def placements(self) -> list[np.ndarray]:
        """Base centre of every object in the tray frame (3), m, in payload order."""
        out: list[np.ndarray | None] = [None] * len(self.objects)
        by_name = {o.name: i for i, o in enumerate(self.objects)}

        def place(i: int, depth: int = 0) -> np.ndarray:
            if out[i] is None:
                o = self.objects[i]
                if o.on is None or depth > len(self.objects):
                    out[i] = np.array([o.position[0], o.position[1], 0.0])
                else:
                    s = by_name.get(o.on)
                    if s is None:
                        out[i] = np.array([o.position[0], o.position[1], 0.0])
                    else:
                        ps = place(s, depth + 1)
                        out[i] = ps + np.array([o.position[0], o.position[1],
                                                self.objects[s].height_m])
            return out[i]

        return [place(i).copy() for i in range(len(self.objects))]

    def carried_by(self, i: int) -> list[int]:
        """Indices of object ``i`` and everything stacked on it, directly or not."""
        out, frontier = [i], [self.objects[i].name]
        while frontier:
            name = frontier.pop()
            for j, o in enumerate(self.objects):
                if o.on == name and j not in out:
                    out.append(j)
                    frontier.append(o.name)
        return out

    @cached_property
    def _liquids(self) -> tuple[Liquid, ...]:
        places = self.placements()
        out = []
        for i, o in enumerate(self.objects):
            if o.liquid:
                out.append(Liquid(len(out), o.name, o.as_cup(), places[i], i))
        return tuple(out)

    def liquids(self) -> tuple[Liquid, ...]:
        """The containers with water, in payload order."""
        return self._liquids

    @cached_property
    def _contacts(self) -> tuple[Contact, ...]:
        places = self.placements()
        liquid_of = {lq.object_index: lq.index for lq in self.liquids()}
        out = []
        for i, o in enumerate(self.objects):
            members = self.carried_by(i)
            masses = np.array([self.objects[j].total_mass for j in members])
            coms = np.array([places[j] + [0, 0, self.objects[j].com_height_total]
                             for j in members])
            M = float(masses.sum())
            c = (masses[:, None] * coms).sum(axis=0) / M
            inertia = np.zeros((3, 3))
            for m, r, j in zip(masses, coms, members, strict=True):
                d = r - c
                inertia += self.objects[j].inertia() + m * (float(d @ d) * np.eye(3)
                                                            - np.outer(d, d))
            fp = (("circle", float(o.radius)) if o.shape == "cylinder"
                  else ("rect", o.size[0] / 2, o.size[1] / 2))
            out.append(Contact(
                name=o.name, support=o.on or "tray", friction=float(o.friction), mass=M, com=c,
                inertia=inertia, base=places[i], footprint=fp,
                liquids=tuple(liquid_of[j] for j in members if j in liquid_of)))
        return tuple(out)

    def contacts(self) -> tuple[Contact, ...]:
        """One :class:`Contact` per object (its base on its support), in payload order."""
        return self._contacts

    @property
    def total_mass(self) -> float:
        """All objects and water, kg."""
        return float(sum(o.total_mass for o in self.objects))

    def with_tray_friction(self, scale: float) -> Payload:
        """A copy with the friction of every object standing on the tray times ``scale`` (a
        slippery tray); object-on-object contacts are unchanged."""
        if scale == 1.0:
            return self
        objs = tuple(o.model_copy(update={"friction": o.friction * scale}) if o.on is None else o
                     for o in self.objects)
        return Payload(objects=objs)

    def first_cup(self) -> CupConfig:
        """The first object as a :class:`CupConfig` (the one-cup views: ``/api/cup``, the
        telemetry's ``cup``); a box gives an empty cup of its footprint.
        """
        o = self.objects[0]
        if o.shape == "cylinder":
            return o.as_cup()
        return CupConfig(radius=min(0.2, min(o.half_extents)), height=min(0.5, o.height_m),
                         fill_height=0.0, mass=o.mass, friction=o.friction)


def as_payload(payload: Payload | CupConfig | list | tuple | dict) -> Payload:
    """A :class:`Payload` from a payload, a :class:`CupConfig` (that cup alone at the tray
    origin, :meth:`Payload.from_cup`) or a list of objects (or ``{"objects": [...]}``).

    Raises:
        PayloadError: an invalid payload; one line naming the object and the field.
        TypeError: none of these.
    """
    if isinstance(payload, Payload):
        return payload
    if isinstance(payload, CupConfig):
        return Payload.from_cup(payload)
    if not (isinstance(payload, list | tuple)
            or (isinstance(payload, dict) and "objects" in payload)):
        raise TypeError(f"payload must be a Payload, a CupConfig or a list of objects, got "
                        f"{type(payload).__name__}")
    try:
        return Payload.model_validate(payload)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        msg = error_message(err)
        loc = [p for p in err["loc"] if p != "objects"]
        if msg.startswith("payload["):
            raise PayloadError(msg) from None
        if not loc:  # the list itself (not a list, empty, too long)
            raise PayloadError(f"payload: {msg}") from None
        where = f"payload[{loc[0]}]" if isinstance(loc[0], int) else error_path(loc[:1])
        rest = error_path(loc[1:])
        raise PayloadError(f"{where}{'.' + rest if rest else ''}: {msg}") from None
