"""The trajectory-check file and verdict: pydantic models (the CLI's file, the REST body).

A file is a MoveIt ``trajectory_msgs/JointTrajectory`` as JSON, optionally wrapped the way
``moveit_msgs/RobotTrajectory`` wraps it, plus an optional payload (or one cup) and check options::

    {"joint_names": ["base_x", "base_y", "base_yaw", "j2n6s300_joint_1", ..., "j2n6s300_joint_6"],
     "points": [{"positions": [...], "time_from_start": 0.0},
                {"positions": [...], "velocities": [...],
                 "time_from_start": {"secs": 2, "nsecs": 0}}],
     "cup": {"radius": 0.035, "height": 0.10, "fill_height": 0.07, "mass": 0.05, "friction": 0.5},
     "options": {"sample_rate_hz": 500, "settle_s": 2.0}}

or ``{"joint_trajectory": {"joint_names": ..., "points": ...}, "cup": ..., "options": ...}``.
Instead of ``cup`` a ``payload`` lists the objects on the tray (:mod:`controller.payload`)::

    "payload": [{"name": "left", "radius": 0.035, "height": 0.10, "mass": 0.05,
                 "friction": 0.5, "position": [0.0, 0.07], "fill_height": 0.07}, ...]

Joints are mapped by name. Required: the robot's arm joints (its URDF's names, root to tip: the
default robot's ``j2n6s300_joint_1`` .. ``_6``; its joint angles, rad, unwrapped). Optional
base joints: ``base_x``, ``base_y`` (m) and ``base_yaw`` (rad) of ``base_link`` in the world, or
MoveIt's planar virtual-joint variables ``<joint>/x``, ``<joint>/y``, ``<joint>/theta``; a
missing base coordinate stays 0 (no base: the base stands at the origin). ``time_from_start`` is
seconds, ROS 1 ``{secs, nsecs}`` or ROS 2 ``{sec, nanosec}``; it must increase strictly.
``velocities`` and ``accelerations`` are optional (empty lists count as absent) and, when every
point has them, shape the interpolation. The robot is at rest before the first point and after
the last: a first or last point with velocities is a velocity step (violation
``velocity_step``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

from pydantic import (
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Payload
from sloshless.controller.validation import StrictModel, format_validation_error

BASE_JOINTS: tuple[str, str, str] = ("base_x", "base_y", "base_yaw")
#: MoveIt planar joint variable suffixes, in the order of :data:`BASE_JOINTS`.
PLANAR_SUFFIXES: tuple[str, str, str] = ("/x", "/y", "/theta")
MAX_POINTS = 20000
MAX_DURATION_S = 600.0
#: Largest magnitude of a position, velocity or acceleration entry (rad, m, per s, per s^2).
MAX_ABS_VALUE = 1e6

ViolationKind = Literal["spill", "slip", "tip", "lift", "joint_limit", "velocity_limit",
                        "nonholonomic", "velocity_step"]


class RosDuration(StrictModel):
    """A ROS duration: ``{secs, nsecs}`` (ROS 1) or ``{sec, nanosec}`` (ROS 2)."""

    secs: int | None = Field(None, ge=0, lt=2**31)  # int32, as ROS has it
    nsecs: int | None = Field(None, ge=0, lt=1_000_000_000)
    sec: int | None = Field(None, ge=0, lt=2**31)
    nanosec: int | None = Field(None, ge=0, lt=1_000_000_000)

    @model_validator(mode="after")
    def _one_style(self) -> RosDuration:
        ros1 = self.secs is not None or self.nsecs is not None
        ros2 = self.sec is not None or self.nanosec is not None
        if ros1 == ros2:
            raise ValueError("give either {secs, nsecs} (ROS 1) or {sec, nanosec} (ROS 2)")
        return self

    @property
    def seconds(self) -> float:
        """The duration, s."""
        whole = self.secs if self.secs is not None else self.sec
        frac = self.nsecs if self.nsecs is not None else self.nanosec
        return float(whole or 0) + float(frac or 0) * 1e-9


def _finite_list(values: list[float], what: str) -> list[float]:
    for v in values:
        if not math.isfinite(v):
            raise ValueError(f"{what} must be finite numbers, got {v}")
        if abs(v) > MAX_ABS_VALUE:
            raise ValueError(f"{what} must be within +-{MAX_ABS_VALUE:g} (rad, m, /s, /s^2), "
                             f"got {v:g}")
    return values


class TrajectoryPoint(StrictModel):
    """One ``trajectory_msgs/JointTrajectoryPoint``. Units: rad, m, rad/s, m/s, s."""

    positions: list[float] = Field(description="one per joint name, rad or m")
    velocities: list[float] = Field(default_factory=list, description="rad/s or m/s; optional")
    accelerations: list[float] = Field(default_factory=list, description="rad/s^2, m/s^2")
    effort: list[float] = Field(default_factory=list, description="ignored")
    time_from_start: float | RosDuration = Field(description="s, or a ROS duration")

    @field_validator("positions", "velocities", "accelerations")
    @classmethod
    def _finite(cls, v: list[float], info) -> list[float]:
        return _finite_list(v, info.field_name)

    @field_validator("time_from_start", mode="before")
    @classmethod
    def _time(cls, v: Any) -> float | RosDuration:
        if isinstance(v, RosDuration):
            return v
        if isinstance(v, dict):
            try:
                return RosDuration.model_validate(v)
            except ValidationError as exc:
                raise ValueError(format_validation_error(exc, more=False)) from None
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError("must be seconds or a ROS duration {secs, nsecs} / {sec, nanosec}")
        try:
            v = float(v)
        except OverflowError:  # a JSON integer beyond the floats
            raise ValueError("must be a finite number of seconds >= 0, got a huge integer"
                             ) from None
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"must be a finite number of seconds >= 0, got {v}")
        return v

    @property
    def t(self) -> float:
        """``time_from_start`` in seconds."""
        v = self.time_from_start
        return v.seconds if isinstance(v, RosDuration) else float(v)


class JointTrajectory(StrictModel):
    """A ``trajectory_msgs/JointTrajectory`` (``header`` accepted and ignored)."""

    header: dict[str, Any] | None = None
    joint_names: list[str] = Field(min_length=1)
    points: list[TrajectoryPoint] = Field(min_length=2, max_length=MAX_POINTS)

    @model_validator(mode="after")
    def _consistent(self) -> JointTrajectory:
        names = self.joint_names
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"joint_names: duplicated {dupes}")
        planar = {n.rsplit("/", 1)[0] for n in names if n.endswith(PLANAR_SUFFIXES)}
        if len(planar) > 1 or (planar and any(n in BASE_JOINTS for n in names)):
            raise ValueError("joint_names: give the base once: base_x/base_y/base_yaw or one "
                             "planar joint's /x, /y, /theta")
        n = len(names)
        prev = -math.inf
        for i, p in enumerate(self.points):
            if len(p.positions) != n:
                raise ValueError(f"points.{i}.positions: {len(p.positions)} values for "
                                 f"{n} joint_names")
            for field in ("velocities", "accelerations"):
                got = len(getattr(p, field))
                if got not in (0, n):
                    raise ValueError(f"points.{i}.{field}: {got} values for {n} joint_names")
            if p.t <= prev:
                raise ValueError(f"points.{i}.time_from_start: {p.t} s is not after the "
                                 f"previous point's {prev} s (time must increase strictly)")
            prev = p.t
        span = self.points[-1].t - self.points[0].t
        if span > MAX_DURATION_S:
            raise ValueError(f"points: the trajectory lasts {span:.4g} s, more than "
                             f"{MAX_DURATION_S:.0f} s")
        return self

    def require_arm(self, arm: Sequence[str]) -> JointTrajectory:
        """This trajectory, checked to name exactly ``arm``'s joints (the robot's, root to tip,
        in any order) besides the base's.

        Raises:
            ValueError: ``joint_names: ...`` naming the unknown or missing joints.
        """
        known = set(arm) | set(BASE_JOINTS)
        names = self.joint_names
        unknown = [n for n in names if n not in known and not n.endswith(PLANAR_SUFFIXES)]
        if unknown:
            raise ValueError(
                f"joint_names: unknown joints {unknown}; expected {list(arm)} and "
                f"optionally {list(BASE_JOINTS)} (or a planar joint's <name>/x, /y, /theta)")
        missing = [n for n in arm if n not in names]
        if missing:
            raise ValueError(f"joint_names: missing arm joints {missing}")
        return self

    def base_column(self, coordinate: int) -> int | None:
        """Column of base coordinate 0 (x), 1 (y) or 2 (yaw) in ``joint_names``, or None."""
        for i, name in enumerate(self.joint_names):
            if name == BASE_JOINTS[coordinate] or name.endswith(PLANAR_SUFFIXES[coordinate]):
                return i
        return None


class CheckOptions(StrictModel):
    """How the trajectory is replayed and judged."""

    sample_rate_hz: float = Field(500.0, ge=50.0, le=5000.0,
                                  description="replay rate of the spline and the water, Hz")
    settle_s: float = Field(2.0, ge=0.0, le=30.0,
                            description="time the water is simulated after the last point, s")
    mu_margin: float = Field(0.0, ge=0.0, lt=1.0,
                             description="fraction of the friction coefficient held back")
    limit_tolerance: float = Field(1e-3, ge=0.0, le=0.2,
                                   description="relative slack on joint position/velocity limits")
    base_max_speed: float | None = Field(
        None, gt=0.0, description="base speed limit (forward; an omni base's sideways too), "
        "m/s; default the robot description's (base.limits.speed.linear)")
    base_max_yaw_rate: float | None = Field(
        None, gt=0.0, description="base yaw-rate limit, rad/s; default the robot "
        "description's (base.limits.speed.angular)")
    lateral_speed_tolerance: float = Field(
        0.01, ge=0.0, description="sideways base speed tolerated before 'nonholonomic', m/s")
    velocity_step_tolerance: float = Field(
        1e-3, ge=0.0, le=1.0,
        description="joint velocity at the first or last point still taken as rest (the robot "
        "is at rest before and after the trajectory; more is a 'velocity_step'), rad/s or m/s")


class TrajectoryCheckRequest(StrictModel):
    """The whole file (or REST body): trajectory, optional payload (or the old one cup),
    options."""

    joint_trajectory: JointTrajectory
    multi_dof_joint_trajectory: dict[str, Any] | None = Field(
        None, description="accepted only when empty; give the base as joints")
    payload: Payload | None = Field(
        None, description="the objects on the tray (a list; controller.payload.PayloadObject); "
        "each friction is its contact's coefficient")
    cup: CupConfig | None = Field(None, description="one cup at the tray origin (or payload)")
    options: CheckOptions = CheckOptions()

    @model_validator(mode="after")
    def _payload_or_cup(self) -> TrajectoryCheckRequest:
        if self.payload is not None and self.cup is not None:
            raise ValueError("give either payload or cup, not both")
        return self

    @model_validator(mode="before")
    @classmethod
    def _lift_flat(cls, data: Any) -> Any:
        flat = isinstance(data, dict) and ("joint_names" in data or "points" in data)
        if flat and "joint_trajectory" not in data:
            data = dict(data)
            traj = {k: data.pop(k) for k in ("header", "joint_names", "points") if k in data}
            data["joint_trajectory"] = traj
        return data

    @field_validator("multi_dof_joint_trajectory")
    @classmethod
    def _no_multi_dof(cls, v: dict[str, Any] | None) -> dict[str, Any] | None:
        if v and (v.get("points") or v.get("joint_names")):
            raise ValueError("not supported: give the base as joints base_x, base_y, base_yaw")
        return v


class Violation(StrictModel):
    """One kind of violation (per joint for the limits) over the whole replay.

    Attributes:
        kind: what was violated.
        detail: the joint (limits) or a short explanation (prefixed ``name:`` for an object of
            a payload of several).
        object: the payload object (spill, slip, tip, lift), else None.
        first_time_s: first violating instant, s from the first point's ``time_from_start``
            origin (``time_from_start`` itself).
        count: number of separate violating intervals.
        duration_s: total violating time, s.
        worst: the worst value of the checked quantity (a margin, a joint value or a speed).
        limit: the bound it was checked against (0 for margins).
        unit: unit of ``worst`` and ``limit``.
    """

    kind: ViolationKind
    detail: str = ""
    object: str | None = None
    first_time_s: float
    count: int
    duration_s: float
    worst: float
    limit: float
    unit: str


class ObjectVerdict(StrictModel):
    """The verdict for one payload object (its water and its contact with its support).

    Attributes:
        name: the object's name.
        liquid: it holds water.
        ok: none of its conditions was violated.
        water_spilled: its water reached the rim.
        min_spill_margin: smallest ``1 - rise / freeboard`` (1 without water).
        max_slosh_deg: largest slosh angle, deg (0 without water).
        min_slip_margin: smallest no-slip margin of its contact, m/s^2.
        min_tip_margin: smallest no-tip margin, m^2/s^2.
        min_normal_mps2: smallest normal specific force on its support, m/s^2.
        violations: the kinds violated (spill, slip, tip, lift).
    """

    name: str
    liquid: bool
    ok: bool
    water_spilled: bool
    min_spill_margin: float
    max_slosh_deg: float
    min_slip_margin: float
    min_tip_margin: float
    min_normal_mps2: float
    violations: list[ViolationKind]


class CheckResult(StrictModel):
    """The verdict. Margins: >= 0 holds (see :mod:`controller.nonprehensile`, slosh.py).

    Attributes:
        spills: any violation at all (water, cup contact or robot limits): re-plan.
        water_spilled: the water itself reached the rim.
        min_spill_margin: smallest ``1 - rise / freeboard`` (1 calm, <= 0 spilled).
        max_slosh_deg: largest slosh angle, deg.
        violations: each kind that occurred, by first time.
        duration_s: time spanned by the points, s.
        checked_s: replayed time including the settling after the last point, s.
        samples: number of replay samples.
        min_slip_margin: smallest no-slip margin, m/s^2.
        min_tip_margin: smallest no-tip margin, m^2/s^2.
        min_normal_mps2: smallest normal specific force of the cup on the tray, m/s^2.
        max_tray_speed_mps: largest tray speed, m/s.
        max_tray_acc_mps2: largest tray acceleration (gravity excluded), m/s^2.
        max_tray_tilt_deg: largest tilt of the tray normal from the vertical, deg.
        cup: the first object as a cup (the payload's ``first_cup``).
        objects: the verdict of each payload object, in payload order.

    The water and contact fields are over the whole payload (any spill, smallest margins).
    """

    spills: bool
    water_spilled: bool
    min_spill_margin: float
    max_slosh_deg: float
    violations: list[Violation]
    duration_s: float
    checked_s: float
    samples: int
    min_slip_margin: float
    min_tip_margin: float
    min_normal_mps2: float
    max_tray_speed_mps: float
    max_tray_acc_mps2: float
    max_tray_tilt_deg: float
    cup: CupConfig
    objects: list[ObjectVerdict] = Field(default_factory=list)

    def first_violation(self) -> str:
        """The earliest violation in words, ``kind (detail) at T s`` (``""``: none)."""
        v = min(self.violations, key=lambda v: v.first_time_s, default=None)
        if v is None:
            return ""
        what = f"{v.kind} ({v.detail})" if v.detail else v.kind
        return f"{what} at {v.first_time_s:.2f} s"
