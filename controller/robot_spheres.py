"""The robot covered by a few spheres, for obstacle clearance (NMPC, start check, guidance).

Spheres (each a point fixed in a link frame and a radius, m), generated from the robot's URDF
and the payload:

- ``base_front``, ``base_rear``: the chassis box (a moving base's), two spheres along its length;
- the arm: its robot description's spheres
  (:attr:`controller.robot_description.RobotDescription.arm_spheres`): the file's ``arm.spheres``
  where it lists them (the default robot's three, tuned with its NMPC), else generated from the
  arm's URDF;
- ``tray``: the tray with everything standing on it (centre above the tray origin at half the
  payload's height, radius the half diagonal of tray and payload).

The NMPC keeps each sphere ``margin`` (m) clear of every obstacle (:mod:`controller.nmpc.
constraints`); the twin measures clearances on the real geometry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from sloshless.controller.collision_spheres import LinkSphere
from sloshless.controller.kinematics import BASE_LINK, TRAY_FRAME, RobotModel
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.urdf_builder import arm_link_names


def _arm_spheres(robot: RobotModel) -> tuple[LinkSphere, ...]:
    """The arm's spheres (module docstring), in the model's link names."""
    names = arm_link_names(robot.description)
    return tuple(LinkSphere(s.name, names[s.frame], s.offset, s.radius)
                 for s in robot.description.arm_spheres.spheres)


def robot_spheres(robot: RobotModel, payload: Payload | None = None) -> tuple[LinkSphere, ...]:
    """The covering spheres of ``robot`` carrying ``payload`` (module docstring)."""
    cfg = robot.config
    L, W, H = cfg.base.chassis_size
    z_c = cfg.base.chassis_bottom_z + H / 2
    r_base = math.sqrt((L / 4) ** 2 + (W / 2) ** 2 + (H / 2) ** 2)
    body = () if robot.base_kind == "fixed" else (
        LinkSphere("base_front", BASE_LINK, (L / 4, 0.0, z_c), r_base),
        LinkSphere("base_rear", BASE_LINK, (-L / 4, 0.0, z_c), r_base))
    top = 0.0
    if payload is not None:
        pl = as_payload(payload)
        for o, base in zip(pl.objects, pl.placements(), strict=True):
            top = max(top, float(base[2]) + o.height_m)
    tl, tw = cfg.tray.size[0], cfg.tray.size[1]
    r_tray = math.sqrt((tl / 2) ** 2 + (tw / 2) ** 2 + (top / 2) ** 2)
    return (*body, *_arm_spheres(robot),
            LinkSphere("tray", TRAY_FRAME, (0.0, 0.0, top / 2), r_tray))


def sphere_centres(robot: RobotModel, spheres: Sequence[LinkSphere], base_pose, q
                   ) -> np.ndarray:
    """World centres ``(n, 3)`` of ``spheres`` at base pose ``(x, y, yaw)`` and arm ``q``, m."""
    poses = robot.link_poses(base_pose, q)
    out = []
    for s in spheres:
        T = poses[s.frame]
        out.append(T[:3, :3] @ np.asarray(s.offset) + T[:3, 3])
    return np.array(out)


def casadi_sphere_centres(robot: RobotModel, spheres: Sequence[LinkSphere]) -> ca.Function:
    """CasADi ``(base (3), q (n_arm)) -> centres (3, n)`` in the world, m."""
    base = ca.SX.sym("base", 3)
    q = ca.SX.sym("q", robot.n_arm)
    cols = []
    for s in spheres:
        if s.frame == BASE_LINK:
            c, sn = ca.cos(base[2]), ca.sin(base[2])
            ox, oy, oz = s.offset
            cols.append(ca.vertcat(base[0] + c * ox - sn * oy, base[1] + sn * ox + c * oy, oz))
        else:
            p, R = robot.casadi_world_fk(s.frame)(base, q)
            cols.append(p + R @ ca.DM(s.offset))
    return ca.Function("robot_sphere_centres", [base, q], [ca.horzcat(*cols)],
                       ["base", "q"], ["centres"])


def sphere_clearance(spheres: Sequence[LinkSphere], centres: np.ndarray,
                     obstacle: Obstacle, t: float = 0.0) -> float:
    """Smallest distance between the spheres (centres ``(n, 3)``, m) and ``obstacle`` at ``t``,
    m (negative: they overlap)."""
    return min(obstacle.distance(c, t) - s.radius for s, c in zip(spheres, centres, strict=True))
