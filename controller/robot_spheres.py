"""The robot covered by a few spheres, for obstacle clearance (NMPC, start check, guidance).

Spheres (each a point fixed in a link frame and a radius, m), generated from the robot's URDF
and the payload:

- ``base_front``, ``base_rear``: the chassis box (a moving base's), two spheres along its length;
- the arm: for the Jaco2 j2n6s300 (the default robot) three hand-placed ones, tuned with its
  NMPC: ``upper_arm`` (midway between shoulder and elbow), ``elbow`` (``j2n6s300_link_3``),
  ``wrist`` (``j2n6s300_link_5``); for any other arm, its robot description's spheres
  (:attr:`controller.robot_description.RobotDescription.arm_spheres`, generated from its URDF);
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

#: The Jaco2 j2n6s300's hand-placed arm spheres: (name, link, radius m); ``upper_arm``'s centre
#: is midway between its link and the next at home, the others' at their link's origin.
JACO2_ARM_SPHERES = (("upper_arm", "j2n6s300_link_2", 0.09), ("elbow", "j2n6s300_link_3", 0.08),
                     ("wrist", "j2n6s300_link_5", 0.08))


def _arm_spheres(robot: RobotModel) -> tuple[LinkSphere, ...]:
    """The arm's spheres (module docstring), in the model's link names."""
    links = {name for _, name, _ in JACO2_ARM_SPHERES}
    if links <= set(robot.description.links):
        poses = robot.link_poses([0.0, 0.0, 0.0], robot.home)
        T2, T3 = poses["j2n6s300_link_2"], poses["j2n6s300_link_3"]
        mid = np.linalg.solve(T2, np.append(0.5 * (T2[:3, 3] + T3[:3, 3]), 1.0))[:3]
        offsets = {"upper_arm": tuple(float(c) for c in mid)}
        return tuple(LinkSphere(name, link, offsets.get(name, (0.0, 0.0, 0.0)), radius)
                     for name, link, radius in JACO2_ARM_SPHERES)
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
