"""What the twin reports: a snapshot (:class:`TwinTelemetry`) and running extremes
(:class:`TwinMetrics`), both updated every physics step.

Frames: world z up; the tray frame is the centre of the tray's top surface, z its normal; an
object's frame (the "cup frame" of the first) is the centre of its base, z its axis. Quaternions
are ``[w, x, y, z]``.

The one-cup fields (``p_world_cup`` .. ``cup_fell``, ``slosh_deg``, ``wall_rise_m``,
``spill_margin``, ``water_*``) of :class:`TwinTelemetry` describe the payload's *first* object;
``spilled``, ``spill_count`` and ``first_spill_t`` the whole payload; ``objects`` lists every
object. :class:`TwinMetrics` aggregates over the whole payload and lists each object.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


@dataclass
class ObjectTelemetry:
    """One payload object now.

    Its *support frame* is the tray frame for an object on the tray, else the frame at the centre
    of its support's top face, axes along the support's.

    Attributes:
        name: the object's name in the payload.
        p_world: centre of its base in the world (3), m.
        quat_world_wxyz: its orientation in the world (4), ``[w, x, y, z]``.
        p_tray: centre of its base in the tray frame (3), m.
        slip_m: distance it has slid on its support since the reset (in the support's plane), m.
        tilt_deg: angle between its axis and its support's normal, deg.
        fell: it fell over, off its support or off the tray (latched).
        liquid: it holds water (the water fields below are its own; else calm defaults).
        slosh_deg: water slosh angle relative to its axis, deg.
        wall_rise_m: rise of the water surface at the wall, m.
        spill_margin: ``1 - rise / freeboard`` (1 calm, <= 0 spilling).
        spilled: its water has spilled since the reset (latched).
        water_normal: upward unit normal of the water surface, object frame (3).
        rise_azimuth_deg: direction of the highest wall point in the object's xy plane, deg
            from its x axis (counter-clockwise).
    """

    name: str
    p_world: np.ndarray
    quat_world_wxyz: np.ndarray
    p_tray: np.ndarray
    slip_m: float
    tilt_deg: float
    fell: bool
    liquid: bool
    slosh_deg: float
    wall_rise_m: float
    spill_margin: float
    spilled: bool
    water_normal: np.ndarray
    rise_azimuth_deg: float


@dataclass
class ObjectMetrics:
    """Extremes of one payload object since the last reset (slip and tilt on its support).

    Attributes:
        name: the object's name.
        spilled: its water spilled (or it fell while holding water).
        min_spill_margin: smallest spill margin (1 for an object without water).
        max_slosh_deg: largest slosh angle, deg.
        max_slip_m: largest slip on its support, m.
        max_tilt_deg: largest tilt on its support, deg.
        fell: it fell (over, off its support or off the tray).
    """

    name: str
    spilled: bool = False
    min_spill_margin: float = 1.0
    max_slosh_deg: float = 0.0
    max_slip_m: float = 0.0
    max_tilt_deg: float = 0.0
    fell: bool = False

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {k: _jsonable(v) for k, v in asdict(self).items()}


@dataclass
class TwinTelemetry:
    """One snapshot of the twin.

    Attributes:
        t: simulated time since the last reset, s.
        base_x: ``base_link`` x in the world, m.
        base_y: ``base_link`` y in the world, m.
        base_yaw: heading, rad.
        base_v: forward speed, m/s.
        base_omega: yaw rate, rad/s.
        q: arm joint angles (6), rad.
        dq: arm joint rates (6), rad/s.
        p_world_tray: tray frame origin in the world (3), m.
        quat_world_tray_wxyz: tray orientation in the world (4), ``[w, x, y, z]``.
        tray_tilt_deg: angle between the tray normal and world z, deg.
        tray_speed_mps: speed of the tray frame origin, m/s.
        tray_acc_mps2: magnitude of its acceleration (gravity excluded), m/s^2.
        ee_speed_mps: speed of the arm's tip link (``arm.tip_link``), m/s.
        ee_acc_mps2: magnitude of its acceleration, m/s^2.
        p_world_cup: cup frame origin (centre of the bottom) in the world (3), m.
        quat_world_cup_wxyz: cup orientation in the world (4), ``[w, x, y, z]``.
        p_tray_cup: cup frame origin in the tray frame (3), m.
        cup_slip_m: distance the cup has slid on the tray since the reset (in the tray plane), m.
        cup_tilt_deg: angle between the cup axis and the tray normal, deg.
        cup_fell: the cup fell over or off the tray (latched).
        slosh_deg: water slosh angle relative to the cup axis, deg.
        wall_rise_m: rise of the water surface at the wall, m.
        spill_margin: ``1 - rise / freeboard`` (1 calm, <= 0 spilling).
        spilled: water has spilled since the reset (latched).
        spill_count: how many separate times it spilled.
        first_spill_t: time of the first spill, s, or ``None``.
        water_normal_cup: upward unit normal of the water surface in the cup frame (3).
        water_rise_azimuth_deg: direction of the highest wall point in the cup's xy plane, deg
            from the cup x axis (counter-clockwise).
        objects: every payload object (:class:`ObjectTelemetry`), in payload order.

    The ``cup_*``, ``slosh_deg``, ``wall_rise_m``, ``spill_margin`` and ``water_*`` fields are the
    first object's; ``spilled`` (any), ``spill_count`` (sum) and ``first_spill_t`` (earliest)
    cover the whole payload.
    """

    t: float
    base_x: float
    base_y: float
    base_yaw: float
    base_v: float
    base_omega: float
    q: np.ndarray
    dq: np.ndarray
    p_world_tray: np.ndarray
    quat_world_tray_wxyz: np.ndarray
    tray_tilt_deg: float
    tray_speed_mps: float
    tray_acc_mps2: float
    ee_speed_mps: float
    ee_acc_mps2: float
    p_world_cup: np.ndarray
    quat_world_cup_wxyz: np.ndarray
    p_tray_cup: np.ndarray
    cup_slip_m: float
    cup_tilt_deg: float
    cup_fell: bool
    slosh_deg: float
    wall_rise_m: float
    spill_margin: float
    spilled: bool
    spill_count: int
    first_spill_t: float | None
    water_normal_cup: np.ndarray
    water_rise_azimuth_deg: float
    objects: list[ObjectTelemetry] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (arrays as lists, non-finite floats as ``None``)."""
        return {k: _jsonable(v) for k, v in asdict(self).items()}


@dataclass
class TwinMetrics:
    """Extremes since the last reset over the whole payload, gathered every physics step.

    Attributes:
        max_slosh_deg: largest slosh angle of any liquid, deg.
        min_spill_margin: smallest spill margin over the liquids.
        max_wall_rise_m: largest wall rise, m.
        spilled: any water spilled (or a container of water fell).
        spill_count: separate spills, summed over the liquids.
        first_spill_t: time of the first spill, s, or ``None``.
        max_cup_slip_m: largest slip of any object on its support, m.
        max_cup_tilt_deg: largest tilt of any object on its support, deg.
        cup_fell: any object fell.
        fell_t: when the first one fell, s, or ``None``.
        max_ee_speed_mps: largest end-effector speed, m/s.
        max_ee_acc_mps2: largest end-effector acceleration, m/s^2.
        max_tray_speed_mps: largest tray speed, m/s.
        max_tray_acc_mps2: largest tray acceleration, m/s^2.
        max_tray_tilt_deg: largest tray tilt from level, deg.
        objects: each object's extremes (:class:`ObjectMetrics`), in payload order.
        collisions: contact events between obstacles and the robot or payload.
        min_clearance_m: smallest distance between the robot and payload and any obstacle, m
            (``None``: no obstacles).
        obstacles: each obstacle's record (:class:`sims.obstacle_bodies.ObstacleMetrics`).
    """

    max_slosh_deg: float = 0.0
    min_spill_margin: float = 1.0
    max_wall_rise_m: float = 0.0
    spilled: bool = False
    spill_count: int = 0
    first_spill_t: float | None = None
    max_cup_slip_m: float = 0.0
    max_cup_tilt_deg: float = 0.0
    cup_fell: bool = False
    fell_t: float | None = None
    max_ee_speed_mps: float = 0.0
    max_ee_acc_mps2: float = 0.0
    max_tray_speed_mps: float = 0.0
    max_tray_acc_mps2: float = 0.0
    max_tray_tilt_deg: float = 0.0
    objects: list[ObjectMetrics] = field(default_factory=list)
    collisions: int = 0
    min_clearance_m: float | None = None
    obstacles: list[Any] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {k: _jsonable(v) for k, v in asdict(self).items()}
