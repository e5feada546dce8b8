"""How each kind of base moves: its velocity inputs and the rate of its pose.

A base's pose is ``(x, y, yaw)`` of ``base_link`` in the world (m, m, rad) for every kind; its
velocity inputs (the first entries of the generalized velocity, of :class:`RobotState`'s
``base_twist` and of what a :class:`~controller.interface.Command` carries) depend on the kind:

- ``diff_drive``: ``(v, omega)``, the forward speed (m/s) and yaw rate (rad/s); no sideways
  motion (nonholonomic);
- ``omni``: ``(vx, vy, omega)``, the velocity of ``base_link``'s origin in its own axes (m/s)
  and the yaw rate (rad/s);
- ``fixed``: none; the pose is the arm's placement and never changes.

:func:`base_motion` gives the :class:`BaseMotion` of a kind; everything that integrates a base,
turns a pose rate into inputs or a command into inputs reads it, so no other module knows the
kinds' inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

#: The kinds of base (``base.kind`` of a robot file).
BASE_KINDS = ("diff_drive", "omni", "fixed")


@dataclass(frozen=True)
class BaseMotion:
    """The velocity inputs of one kind of base.

    Attributes:
        kind: ``diff_drive``, ``omni`` or ``fixed``.
        inputs: the inputs' names in order (``v``, ``omega``; ``vx``, ``vy``, ``omega``; none).
        axes: ``linear`` or ``angular`` for each input (which of a base's limits apply).
    """

    kind: str
    inputs: tuple[str, ...]
    axes: tuple[str, ...]

    @property
    def n(self) -> int:
        """Number of velocity inputs."""
        return len(self.inputs)

    @property
    def moves(self) -> bool:
        """Whether the base moves at all (not ``fixed``)."""
        return self.n > 0

    @property
    def holonomic(self) -> bool:
        """Whether the base can move sideways (``omni``)."""
        return self.kind == "omni"

    @property
    def yaw_rate(self) -> int | None:
        """The index of the yaw rate among the inputs (``None``: a fixed base)."""
        return self.inputs.index("omega") if "omega" in self.inputs else None

    def pose_rate(self, yaw: Any, nu: Any, lib: Any = np) -> tuple[Any, Any, Any]:
        """``(dx/dt, dy/dt, dyaw/dt)`` of the pose (world, m/s, rad/s) at heading ``yaw`` (rad)
        under the inputs ``nu`` (indexable; NumPy or CasADi through ``lib``, which has ``cos``
        and ``sin``)."""
        if self.kind == "fixed":
            return 0.0 * yaw, 0.0 * yaw, 0.0 * yaw
        c, s = lib.cos(yaw), lib.sin(yaw)
        if self.kind == "diff_drive":
            return nu[0] * c, nu[0] * s, nu[1]
        return nu[0] * c - nu[1] * s, nu[0] * s + nu[1] * c, nu[2]

    def inputs_of_rate(self, yaw: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                       dyaw: np.ndarray) -> np.ndarray:
        """The inputs ``(n, self.n)`` that give the pose rates ``(dx, dy, dyaw)`` (each
        ``(n,)``, world, m/s, rad/s) at the headings ``yaw`` (rad): a diff-drive base's forward
        speed is the rate's component along its heading (the sideways one it cannot take)."""
        yaw = np.asarray(yaw, float)
        c, s = np.cos(yaw), np.sin(yaw)
        forward = c * dx + s * dy
        if self.kind == "diff_drive":
            return np.column_stack([forward, dyaw])
        if self.kind == "omni":
            return np.column_stack([forward, -s * dx + c * dy, dyaw])
        return np.zeros((yaw.size, 0))

    def of_command(self, v: float, vy: float, omega: float) -> list[float]:
        """The inputs of a command's forward speed ``v``, sideways speed ``vy`` (m/s, base
        axes) and yaw rate ``omega`` (rad/s)."""
        if self.kind == "diff_drive":
            return [v, omega]
        if self.kind == "omni":
            return [v, vy, omega]
        return []

    def to_command(self, nu: Any) -> tuple[float, float, float]:
        """``(v, vy, omega)`` of a command from the inputs ``nu``."""
        if self.kind == "diff_drive":
            return float(nu[0]), 0.0, float(nu[1])
        if self.kind == "omni":
            return float(nu[0]), float(nu[1]), float(nu[2])
        return 0.0, 0.0, 0.0

    def integrate(self, pose: Any, nu: Any, dt: float) -> np.ndarray:
        """The pose after ``dt`` s at the constant inputs ``nu`` (exact: an arc, or straight)."""
        v, vy, omega = self.to_command(nu)
        return integrate_twist(pose, v, vy, omega, dt)


_MOTIONS = {
    "diff_drive": BaseMotion("diff_drive", ("v", "omega"), ("linear", "angular")),
    "omni": BaseMotion("omni", ("vx", "vy", "omega"), ("linear", "linear", "angular")),
    "fixed": BaseMotion("fixed", (), ()),
}


def base_motion(kind: str) -> BaseMotion:
    """The :class:`BaseMotion` of a base ``kind``.

    Raises:
        ValueError: not a kind of :data:`BASE_KINDS`.
    """
    try:
        return _MOTIONS[kind]
    except KeyError:
        raise ValueError(f"base kind {kind!r}: expected one of {', '.join(BASE_KINDS)}") from None


def integrate_twist(pose: Any, v: float, vy: float, omega: float, dt: float) -> np.ndarray:
    """Exact pose after ``dt`` s at the constant velocity ``(v, vy)`` of ``base_link``'s origin
    in its own axes (m/s) and yaw rate ``omega`` (rad/s), from ``pose`` ``(x, y, yaw)`` (world,
    m, m, rad): an arc, or straight."""
    x, y, yaw = (float(c) for c in pose)
    dyaw = omega * dt
    if abs(dyaw) < 1e-9:  # straight (second-order term of the arc kept)
        mid = yaw + 0.5 * dyaw
        c, s = math.cos(mid), math.sin(mid)
        if vy == 0.0:
            return np.array([x + v * dt * c, y + v * dt * s, yaw + dyaw])
        return np.array([x + (v * c - vy * s) * dt, y + (v * s + vy * c) * dt, yaw + dyaw])
    if vy == 0.0:
        r = v / omega
        return np.array([
            x + r * (math.sin(yaw + dyaw) - math.sin(yaw)),
            y - r * (math.cos(yaw + dyaw) - math.cos(yaw)),
            yaw + dyaw,
        ])
    ds = math.sin(yaw + dyaw) - math.sin(yaw)
    dc = math.cos(yaw + dyaw) - math.cos(yaw)
    return np.array([x + (v * ds + vy * dc) / omega, y + (vy * ds - v * dc) / omega, yaw + dyaw])
