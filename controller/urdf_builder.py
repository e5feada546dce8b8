"""Build the whole-robot URDF (Jackal + j2n6s300 + tray) from a :class:`RobotConfig`.

Primitive geometry only (boxes and cylinders), with solid-body inertias. The arm's joint chain is
Kinova's (:mod:`controller.kinova_j2n6s300`); each arm link is drawn as a cylinder from its origin
to the next joint's origin. The shipped ``controller/data/sloshless_robot.urdf`` is this module's
output for the default config (``sloshless urdf`` rewrites it; a test checks they agree).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from controller import kinova_j2n6s300 as kin
from controller.angles import tilt_of_cos
from controller.robot_config import RobotConfig

BASE_LINK = "base_link"
CHASSIS_LINK = "chassis_link"
TRAY_LINK = "tray"
WHEEL_JOINTS: tuple[str, ...] = tuple(
    f"{side}_wheel_joint" for side in ("front_left", "front_right", "rear_left", "rear_right")
)


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _rpy_z_to(direction: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy of a rotation that takes +z onto ``direction`` (any length > 0)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    # Rotation R = Rz(yaw) Ry(pitch) with R e_z = d.
    pitch = tilt_of_cos(float(d[2]))
    yaw = math.atan2(d[1], d[0]) if math.hypot(d[0], d[1]) > 1e-12 else 0.0
    return (0.0, pitch, yaw)


def _origin(parent: ET.Element, xyz: Sequence[float], rpy: Sequence[float] = (0, 0, 0)) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))


def _inertial(link: ET.Element, mass: float, diag: Sequence[float], xyz=(0, 0, 0), rpy=(0, 0, 0)):
    inertial = ET.SubElement(link, "inertial")
    _origin(inertial, xyz, rpy)
    ET.SubElement(inertial, "mass", value=f"{mass:.10g}")
    ET.SubElement(
        inertial, "inertia", ixx=f"{diag[0]:.10g}", ixy="0", ixz="0",
        iyy=f"{diag[1]:.10g}", iyz="0", izz=f"{diag[2]:.10g}",
    )


def _shape(link: ET.Element, tag: str, geometry: dict[str, str], xyz, rpy, rgba: str) -> None:
    for kind in ("visual", "collision"):
        el = ET.SubElement(link, kind)
        _origin(el, xyz, rpy)
        geom = ET.SubElement(el, "geometry")
        ET.SubElement(geom, tag, **geometry)
        if kind == "visual":
            mat = ET.SubElement(el, "material", name=f"{link.get('name')}_material")
            ET.SubElement(mat, "color", rgba=rgba)


def box_inertia(mass: float, size: Sequence[float]) -> tuple[float, float, float]:
    """Principal inertias of a solid box of side lengths ``size`` (m), kg m^2."""
    x, y, z = size
    return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)


def cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal inertias of a solid cylinder along z, kg m^2."""
    side = mass * (3 * radius * radius + length * length) / 12
    return (side, side, mass * radius * radius / 2)


def _box_link(robot, name, mass, size, xyz, rgba, rpy=(0, 0, 0)) -> ET.Element:
    link = ET.SubElement(robot, "link", name=name)
    _inertial(link, mass, box_inertia(mass, size), xyz, rpy)
    _shape(link, "box", {"size": _fmt(size)}, xyz, rpy, rgba)
    return link


def _cylinder_link(robot, name, mass, radius, start, end, rgba) -> ET.Element:
    start, end = np.asarray(start, float), np.asarray(end, float)
    link = ET.SubElement(robot, "link", name=name)
    length = float(np.linalg.norm(end - start))
    if length < 1e-6:
        _inertial(link, mass, (1e-5, 1e-5, 1e-5))
        return link
    mid, rpy = (start + end) / 2, _rpy_z_to(end - start)
    _inertial(link, mass, cylinder_inertia(mass, radius, length), mid, rpy)
    _shape(link, "cylinder", {"radius": f"{radius:.10g}", "length": f"{length:.10g}"},
           mid, rpy, rgba)
    return link


def _joint(robot, name, kind, parent, child, xyz, rpy, axis=None, limit=None) -> ET.Element:
    joint = ET.SubElement(robot, "joint", name=name, type=kind)
    _origin(joint, xyz, rpy)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    if axis is not None:
        ET.SubElement(joint, "axis", xyz=_fmt(axis))
    if limit is not None:
        ET.SubElement(joint, "limit", **{k: f"{v:.10g}" for k, v in limit.items()})
    return joint


def build_urdf(config: RobotConfig) -> str:
    """Return the whole robot's URDF as a string."""
    robot = ET.Element("robot", name="sloshless_jackal_j2n6s300")
    base = config.base
    # base_link: on the ground under the chassis centre (no mass; the chassis carries it).
    ET.SubElement(robot, "link", name=BASE_LINK)
    cz = base.chassis_bottom_z + base.chassis_size[2] / 2
    _box_link(robot, CHASSIS_LINK, base.chassis_mass, base.chassis_size, (0, 0, 0),
              "0.15 0.15 0.15 1")
    _joint(robot, "chassis_joint", "fixed", BASE_LINK, CHASSIS_LINK, (0, 0, cz), (0, 0, 0))
    # Wheels: continuous joints about their axles (y); the cylinder is rotated to lie along y.
    for joint_name in WHEEL_JOINTS:
        front = joint_name.startswith("front")
        left = "left" in joint_name
        link_name = joint_name.replace("_joint", "_link")
        link = ET.SubElement(robot, "link", name=link_name)
        inertia = cylinder_inertia(base.wheel_mass, base.wheel_radius, base.wheel_width)
        _inertial(link, base.wheel_mass, inertia, (0, 0, 0), (math.pi / 2, 0, 0))
        _shape(link, "cylinder", {"radius": f"{base.wheel_radius:.10g}",
                                  "length": f"{base.wheel_width:.10g}"},
               (0, 0, 0), (math.pi / 2, 0, 0), "0.05 0.05 0.05 1")
        xyz = ((1 if front else -1) * base.wheelbase / 2, (1 if left else -1) * base.track / 2,
               base.wheel_radius - cz)
        _joint(robot, joint_name, "continuous", CHASSIS_LINK, link_name, xyz, (0, 0, 0),
               axis=(0, 1, 0), limit={"effort": 20.0, "velocity": 2.0 / base.wheel_radius})
    # Arm mount and the Kinova chain.
    mount = config.arm_mount
    _joint(robot, f"{kin.PREFIX}_joint_base", "fixed", BASE_LINK, kin.BASE_LINK, mount.xyz,
           (0, 0, mount.yaw))
    next_origin = {j.parent: j.xyz for j in kin.ARM_CHAIN}
    colours = ("0.85 0.85 0.88 1", "0.25 0.25 0.3 1")
    for i, link_name in enumerate((kin.BASE_LINK, *kin.ARM_LINKS)):
        _cylinder_link(robot, link_name, kin.LINK_MASSES[link_name], kin.LINK_RADII[link_name],
                       (0, 0, 0), next_origin[link_name], colours[i % 2])
    for i, j in enumerate(kin.ARM_CHAIN):
        if j.kind == "fixed":
            ET.SubElement(robot, "link", name=j.child)
            _joint(robot, j.name, "fixed", j.parent, j.child, j.xyz, j.rpy)
            continue
        limit = {"effort": kin.EFFORT_LIMITS[i], "velocity": kin.VELOCITY_LIMITS[i]}
        if j.kind == "revolute":
            limit = {"lower": j.lower, "upper": j.upper, **limit}
        _joint(robot, j.name, j.kind, j.parent, j.child, j.xyz, j.rpy, axis=(0, 0, 1), limit=limit)
    # The tray: origin at the centre of its top surface, z along its normal.
    tray = config.tray
    t = tray.size[2]
    _box_link(robot, TRAY_LINK, tray.mass, tray.size, (0, 0, -t / 2), "0.75 0.55 0.3 1")
    _joint(robot, "tray_joint", "fixed", kin.EE_LINK, TRAY_LINK, tray.xyz, tray.rpy)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
