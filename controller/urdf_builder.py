"""Build the whole-robot URDF (base + arm chain + tray) from a robot description and a
:class:`RobotConfig`.

The base is primitive geometry (a chassis box and four wheels, solid-body inertias). The arm is
the chain ``root_link`` -> ``tip_link`` out of the description's URDF
(:mod:`controller.robot_description`), its joints, inertials and primitive geometry as written
there; a link drawn only by meshes (which need not be vendored) is drawn as a cylinder from its
origin to the next joint's origin instead.
The shipped ``controller/data/sloshless_robot.urdf`` is this module's output for the default robot
(``sloshless urdf`` rewrites it; a test checks they agree).
"""

from __future__ import annotations

import copy
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from sloshless.controller.angles import tilt_of_cos
from sloshless.controller.robot_config import RobotConfig

if TYPE_CHECKING:
    from sloshless.controller.robot_description import RobotDescription

BASE_LINK = "base_link"
CHASSIS_LINK = "chassis_link"
TRAY_LINK = "tray"
WHEEL_JOINTS: tuple[str, ...] = tuple(
    f"{side}_wheel_joint" for side in ("front_left", "front_right", "rear_left", "rear_right")
)


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _fmt_exact(values: Sequence[float]) -> str:
    """The shortest text that reads back as the same floats (for the mount and the tray, which
    the robot file gives and the description's kinematics use as they are)."""
    texts = (repr(float(v)) for v in values)
    return " ".join(t[:-2] if t.endswith(".0") else t for t in texts)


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


#: Links of the robot around the arm; an arm link of one of these names (Gen3's and UR's root
#: link is ``base_link``) is renamed with :data:`ARM_LINK_PREFIX` in the whole-robot URDF.
ROBOT_LINKS: frozenset[str] = frozenset(
    {BASE_LINK, CHASSIS_LINK, TRAY_LINK, *(j.replace("_joint", "_link") for j in WHEEL_JOINTS)})
ARM_LINK_PREFIX = "arm_"
MOUNT_JOINT = "arm_mount_joint"
_GEOMETRY = ("box", "cylinder", "sphere")
_ARM_COLOURS = ("0.85 0.85 0.88 1", "0.25 0.25 0.3 1")


def arm_link_names(description: RobotDescription) -> dict[str, str]:
    """The whole-robot URDF's name of each link of the arm chain (the description's name, unless
    it is one of :data:`ROBOT_LINKS`)."""
    return {link: ARM_LINK_PREFIX + link if link in ROBOT_LINKS else link
            for link in description.links}


def _base(robot: ET.Element, base) -> None:
    """A Jackal-like chassis box and four wheels under ``base_link`` (:class:`BaseConfig`)."""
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


def _arm_link(source: ET.Element | None, name: str, next_origin, radius: float, colour: str
              ) -> ET.Element:
    """The whole-robot URDF's copy of an arm link: its inertial and its primitive visuals and
    collisions as the arm's URDF gives them; a link drawn only by meshes (which may be missing)
    gets a cylinder from its origin to the next joint's origin instead."""
    link = ET.Element("link", name=name)
    if source is None:
        return link
    kept = []
    for child in source:
        if child.tag in ("visual", "collision"):
            geometry = child.find("geometry")
            if geometry is None or not any(geometry.find(t) is not None for t in _GEOMETRY):
                continue
            kept.append(child.tag)
        link.append(copy.deepcopy(child))
    if "collision" not in kept and next_origin is not None:
        start, end = np.zeros(3), np.asarray(next_origin, float)
        length = float(np.linalg.norm(end - start))
        if length >= 1e-6:
            mid, rpy = (start + end) / 2, _rpy_z_to(end - start)
            _shape(link, "cylinder", {"radius": f"{radius:.10g}", "length": f"{length:.10g}"},
                   mid, rpy, colour)
    return link


def _plain(element: ET.Element) -> ET.Element:
    """``element`` without other tools' namespaced attributes and elements (Drake's
    ``drake:acceleration``, ...), which URDF readers do not know."""
    for el in element.iter():
        for key in [k for k in el.attrib if k.startswith("{")]:
            del el.attrib[key]
        for child in [c for c in el if isinstance(c.tag, str) and c.tag.startswith("{")]:
            el.remove(child)
    return element


def _apply_limits(joint: ET.Element, arm_joint) -> None:
    """The file's limits on a copied joint (an :class:`~controller.robot_description.ArmJoint`):
    a revolute joint the file treats as continuous becomes one, and a velocity limit the file
    overrides is written (as the description's float reads back)."""
    limit = joint.find("limit")
    if arm_joint.continuous and joint.get("type") == "revolute":
        joint.set("type", "continuous")
        if limit is not None:
            limit.attrib.pop("lower", None)
            limit.attrib.pop("upper", None)
    elif limit is not None and not arm_joint.continuous:
        limit.set("lower", _fmt_exact([arm_joint.lower]))
        limit.set("upper", _fmt_exact([arm_joint.upper]))
    if limit is None:
        limit = ET.SubElement(joint, "limit", effort="0")
    if limit.get("velocity") is None or float(limit.get("velocity")) != arm_joint.velocity:
        limit.set("velocity", _fmt_exact([arm_joint.velocity]))


def _arm(robot: ET.Element, description: RobotDescription, names: dict[str, str]) -> None:
    """The arm chain out of the description's URDF, links renamed by ``names``: the root and
    every moving joint's child first, then the joints in order (a fixed joint's child just
    before it), as the arm's URDF writes them."""
    source = ET.fromstring(description.urdf)
    links = {el.get("name"): el for el in source.findall("link")}
    joints = {el.get("name"): el for el in source.findall("joint")}
    next_origin = {j.parent: j.xyz for j in description.chain}
    radius = description.spec.arm.sphere_radius
    fixed_children = {j.child for j in description.chain if j.kind == "fixed"}
    bodies = [link for link in description.links if link not in fixed_children]
    colour = {link: _ARM_COLOURS[i % 2] for i, link in enumerate(description.links)}
    limits = {j.name: j for j in description.joints}

    def link_of(name: str) -> ET.Element:
        return _arm_link(links.get(name), names[name], next_origin.get(name), radius,
                         colour[name])

    for name in bodies:
        robot.append(_plain(link_of(name)))
    for j in description.chain:
        if j.kind == "fixed":
            robot.append(_plain(link_of(j.child)))
        joint = copy.deepcopy(joints[j.name])
        if j.name in limits:
            _apply_limits(joint, limits[j.name])
        for tag in ("parent", "child"):
            el = joint.find(tag)
            el.set("link", names[el.get("link")])
        for extra in [c for c in joint if c.tag not in ("origin", "parent", "child", "axis",
                                                         "limit")]:
            joint.remove(extra)  # dynamics, mimic, safety_controller, calibration
        robot.append(_plain(joint))


def build_urdf(config: RobotConfig, description: RobotDescription | None = None) -> str:
    """Return the whole robot's URDF as a string: the base (a chassis and wheels from
    ``config.base`` for a moving base; nothing but ``base_link`` for a fixed one), the arm chain
    of ``description`` (default: the default robot's) mounted at ``config.arm_mount``, and the
    tray at ``config.tray`` in the chain's tip link."""
    if description is None:
        from sloshless.controller.robot_description import default_robot_description

        description = default_robot_description()
    name = "sloshless_" + re.sub(r"\W", "_", description.name)
    robot = ET.Element("robot", name=name)
    # base_link: on the ground under the chassis centre (no mass; the chassis carries it).
    ET.SubElement(robot, "link", name=BASE_LINK)
    if description.base_kind != "fixed":
        _base(robot, config.base)
    names = arm_link_names(description)
    mount = config.arm_mount
    joint = _joint(robot, MOUNT_JOINT, "fixed", BASE_LINK, names[description.root_link], (0, 0, 0),
                   (0, 0, 0))
    joint.find("origin").attrib.update(xyz=_fmt_exact(mount.xyz), rpy=_fmt_exact(mount.rpy))
    _arm(robot, description, names)
    # The tray: origin at the centre of its top surface, z along its normal.
    tray = config.tray
    t = tray.size[2]
    _box_link(robot, TRAY_LINK, tray.mass, tray.size, (0, 0, -t / 2), "0.75 0.55 0.3 1")
    joint = _joint(robot, "tray_joint", "fixed", names[description.tip_link], TRAY_LINK,
                   (0, 0, 0), (0, 0, 0))
    joint.find("origin").attrib.update(xyz=_fmt_exact(tray.xyz), rpy=_fmt_exact(tray.rpy))
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
