"""Which tray goals are reachable at all: inside the arena, above the floor, outside the robot's own
base, and below the arm's reach above the base.

The base can drive anywhere in the arena, so the horizontal bound is the arena's. The vertical
bounds: the tray's underside must clear the floor (the tray frame's origin is the centre of its
top surface, so it may not go lower than the tray's thickness above the ground); the top is the
highest point the tray frame can reach: the shoulder's height above the ground plus the summed
link offsets from the shoulder to the tray (an upper bound on the arm's reach, read from the URDF
chain). A goal inside the chassis box of the base where it stands now (its footprint, from the
ground to the top plate) is refused too: the tray would have to be inside the robot. An arm on a
fixed base reaches no farther from its shoulder than that bound in any direction. World frame, z
up, m.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sloshless.app.errors import InfeasibleGoalError
from sloshless.app.settings import ArenaBounds
from sloshless.controller.kinematics import RobotModel


@dataclass(frozen=True)
class Workspace:
    """Reachable region of the tray frame origin, world frame, m.

    Attributes:
        arena: the horizontal bounds and the ground height.
        z_max: the highest tray origin the arm can reach above the base, m.
        z_min: the lowest tray origin: the ground plus the tray's thickness, m.
        base_half: half length and half width of the chassis footprint, m (``base_link`` x, y).
        base_top: height of the chassis top plate above the ground, m.
        fixed_reach: a fixed base's arm: its shoulder in ``base_link`` (m) and how far from it
            the tray origin can be (m, the same bound as ``z_max``); ``None``: the base moves.
    """

    arena: ArenaBounds
    z_max: float
    z_min: float = 0.0
    base_half: tuple[float, float] = (0.0, 0.0)
    base_top: float = 0.0
    fixed_reach: tuple[tuple[float, float, float], float] | None = None

    @classmethod
    def for_robot(cls, robot: RobotModel, arena: ArenaBounds) -> Workspace:
        """The workspace of ``robot`` in ``arena``."""
        shoulder, reach = robot.arm_reach()
        base = robot.config.base
        fixed = (None if robot.base_motion.moves
                 else (tuple(float(c) for c in shoulder), reach))
        return cls(arena=arena, z_max=float(shoulder[2]) + reach,
                   z_min=arena.z_min + float(robot.config.tray.size[2]),
                   base_half=(base.chassis_size[0] / 2, base.chassis_size[1] / 2),
                   base_top=base.chassis_bottom_z + base.chassis_size[2], fixed_reach=fixed)

    def check(self, position: Sequence[float],
              base_pose: Sequence[float] | None = None) -> None:
        """Raise :class:`InfeasibleGoalError` naming the coordinate that is out of bounds.

        Args:
            position: the tray frame origin's goal, world, m.
            base_pose: where the base stands now, ``(x, y, yaw)`` (m, m, rad); None: the check
                against the robot's own chassis is skipped.
        """
        x, y, z = (float(c) for c in position)
        a = self.arena
        if not all(math.isfinite(c) for c in (x, y, z)):
            raise InfeasibleGoalError("position must be finite", field="position")
        for i, (name, c, lo, hi) in enumerate((("x", x, a.x_min, a.x_max),
                                                ("y", y, a.y_min, a.y_max))):
            if not lo <= c <= hi:
                raise InfeasibleGoalError(
                    f"{name} = {c:g} m is outside the arena [{lo:g}, {hi:g}] m",
                    field=f"position.{i}")
        if z < a.z_min:
            raise InfeasibleGoalError(f"z = {z:g} m is below the ground ({a.z_min:g} m)",
                                      field="position.2")
        if base_pose is not None and self.inside_base((x, y, z), base_pose):
            bx, by, byaw = (float(v) for v in base_pose)
            raise InfeasibleGoalError(
                f"({x:g}, {y:g}, {z:g}) m is inside the robot's base (its chassis, "
                f"{2 * self.base_half[0]:.3f} x {2 * self.base_half[1]:.3f} m up to "
                f"z = {self.base_top:.3f} m, stands at x = {bx:.3f} m, y = {by:.3f} m, "
                f"yaw = {byaw:.3f} rad)", field="position")
        if z < self.z_min:
            raise InfeasibleGoalError(
                f"z = {z:g} m would put the tray's underside below the floor (the tray origin is "
                f"its top surface: at least {self.z_min:g} m)", field="position.2")
        if z > self.z_max:
            raise InfeasibleGoalError(
                f"z = {z:g} m is above the arm's reach over the base ({self.z_max:.3f} m)",
                field="position.2")
        if base_pose is not None and self.fixed_reach is not None:
            (sx, sy, sz), reach = self.fixed_reach
            bx, by, byaw = (float(v) for v in base_pose)
            c, s = math.cos(byaw), math.sin(byaw)
            d = math.dist((x, y, z), (bx + c * sx - s * sy, by + s * sx + c * sy, sz))
            if d > reach:
                raise InfeasibleGoalError(
                    f"({x:g}, {y:g}, {z:g}) m is beyond the reach of the arm on its fixed base: "
                    f"{d:.3f} m from its shoulder, which reaches {reach:.3f} m", field="position")

    def inside_base(self, position: Sequence[float], base_pose: Sequence[float]) -> bool:
        """Whether ``position`` (world, m) lies in the chassis box of the base at ``base_pose``."""
        x, y, z = (float(c) for c in position)
        bx, by, byaw = (float(v) for v in base_pose)
        c, s = math.cos(byaw), math.sin(byaw)
        dx, dy = x - bx, y - by
        fwd, left = c * dx + s * dy, -s * dx + c * dy  # in base_link
        return (abs(fwd) <= self.base_half[0] and abs(left) <= self.base_half[1]
                and z <= self.base_top)
