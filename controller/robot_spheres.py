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

The arm must also keep clear of its own payload: :func:`payload_cores` gives each object on the
tray as a vertical segment (its axis, from its base to its top, in the tray frame) and a radius
(its footprint's circumscribed one), :func:`tray_relative_spheres` the arm's spheres that move
relative to the tray (those on the links before the last joint that moves the tray), and
:func:`payload_clearances` their clearance, which the NMPC keeps above a margin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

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


@dataclass(frozen=True)
class PayloadCore:
    """An object on the tray as the arm must keep clear of it: a vertical segment and a radius.

    Attributes:
        name: the object's name.
        base: the centre of its base in the tray frame, m.
        height: the segment's length along the tray's z, m (the object's height).
        radius: its footprint's circumscribed radius, m.
    """

    name: str
    base: tuple[float, float, float]
    height: float
    radius: float


def payload_cores(payload: Payload) -> tuple[PayloadCore, ...]:
    """Every object of ``payload`` as a :class:`PayloadCore`, in payload order."""
    pl = as_payload(payload)
    return tuple(
        PayloadCore(o.name, tuple(float(v) for v in base), float(o.height_m),
                    float(math.hypot(*o.half_extents)))
        for o, base in zip(pl.objects, pl.placements(), strict=True))


def tray_relative_spheres(robot: RobotModel, spheres: Sequence[LinkSphere]) -> tuple[int, ...]:
    """The indices of the arm's spheres among ``spheres`` that move relative to the tray: those
    of the arm's links (not the base's, not the tray's) that the last joint moving the tray does
    not carry with it (a link after it is fixed to the tray: the UR's wrist 3, a flange)."""
    model = robot.model
    tray_joint = model.frames[model.getFrameId(TRAY_FRAME)].parentJoint
    arm = {s.name for s in _arm_spheres(robot)}
    return tuple(i for i, s in enumerate(spheres) if s.name in arm
                 and model.frames[model.getFrameId(s.frame)].parentJoint != tray_joint)


def segment_distance(c, a, u, h: float, lib=np):
    """Distance from the point ``c`` to the segment from ``a`` along the unit vector ``u`` for
    ``h`` (m; NumPy, or CasADi with ``lib=casadi``, whose distance is smoothed by 1e-12 m^2)."""
    d = c - a
    if lib is np:
        t = float(np.clip(d @ u, 0.0, h))
        return float(np.linalg.norm(d - t * u))
    t = lib.fmin(lib.fmax(lib.dot(d, u), 0.0), h)
    return lib.sqrt(lib.sumsqr(d - t * u) + 1e-12)


def pair_clearances(robot: RobotModel, spheres: Sequence[LinkSphere], payload: Payload,
                    base_pose, q) -> np.ndarray:
    """The clearance (m; negative: they overlap) between each object of ``payload`` and each of
    the arm's spheres that move relative to the tray (:func:`tray_relative_spheres`, in that
    order), ``(n_objects, n_spheres)``, at base pose ``(x, y, yaw)`` and arm ``q``."""
    centres = sphere_centres(robot, spheres, base_pose, q)
    p, R = robot.frame_pose(np.asarray(base_pose, float), np.asarray(q, float), TRAY_FRAME)
    free = tray_relative_spheres(robot, spheres)
    cores = payload_cores(payload)
    out = np.zeros((len(cores), len(free)))
    for k, core in enumerate(cores):
        a = p + R @ np.asarray(core.base)
        for j, i in enumerate(free):
            out[k, j] = (segment_distance(centres[i], a, R[:, 2], core.height) - core.radius
                         - spheres[i].radius)
    return out


def payload_clearances(robot: RobotModel, spheres: Sequence[LinkSphere], payload: Payload,
                       base_pose, q) -> np.ndarray:
    """The smallest clearance of each object of ``payload`` from the arm
    (:func:`pair_clearances`), m; ``inf`` where the arm has no sphere that moves relative to
    the tray."""
    pairs = pair_clearances(robot, spheres, payload, base_pose, q)
    return pairs.min(axis=1) if pairs.shape[1] else np.full(pairs.shape[0], math.inf)
