"""The arm of a robot description as a URDF that every loader can read, meshes or not.

A vendored URDF often names meshes that are not there (``package://kortex_description/...``);
pybullet then refuses the whole file. :func:`primitive_arm_urdf` writes the chain ``root_link`` ->
``tip_link`` alone: each link keeps its inertial and the visual and collision elements it can
show (primitives, and meshes that are found, their paths made absolute); a link whose geometry is
missing is drawn as a capsule along its frame (a cylinder from its origin to the next link's and a
sphere at each end, of ``arm.sphere_radius``), as its collision spheres cover it. The joints are
the URDF's own (less other tools' namespaced attributes), so the kinematics are unchanged.
SI units: m.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import numpy as np

from sloshless.controller.collision_spheres import resolve_mesh
from sloshless.controller.robot_description import RobotDescription

CAPSULE_RGBA = "0.6 0.62 0.68 1"


def _fmt(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _rpy_z_to(direction: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy of a rotation taking +z onto ``direction`` (any length > 0): Rz(yaw) Ry(pitch)."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    pitch = float(np.arctan2(np.hypot(d[0], d[1]), d[2]))
    yaw = float(np.arctan2(d[1], d[0])) if np.hypot(d[0], d[1]) > 1e-12 else 0.0
    return (0.0, pitch, yaw)


def _add_shape(link: ET.Element, tag: str, attrs: dict[str, str], xyz, rpy=(0, 0, 0)) -> None:
    for kind in ("visual", "collision"):
        el = ET.SubElement(link, kind)
        ET.SubElement(el, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
        ET.SubElement(ET.SubElement(el, "geometry"), tag, **attrs)
        if kind == "visual":
            material = ET.SubElement(el, "material", name="sloshless_capsule")
            ET.SubElement(material, "color", rgba=CAPSULE_RGBA)


def _capsule(link: ET.Element, end: np.ndarray | None, radius: float) -> None:
    """A capsule from the link's origin to ``end`` (m, in the link frame; ``None`` or zero: a
    sphere at the origin)."""
    r = {"radius": f"{radius:.10g}"}
    _add_shape(link, "sphere", r, (0, 0, 0))
    if end is None or float(np.linalg.norm(end)) < 1e-6:
        return
    length = float(np.linalg.norm(end))
    _add_shape(link, "cylinder", {**r, "length": f"{length:.10g}"}, end / 2, _rpy_z_to(end))
    _add_shape(link, "sphere", r, end)


def primitive_arm_urdf(desc: RobotDescription) -> str:
    """The arm's chain as URDF text loadable without its missing meshes (module docstring)."""
    source = ET.fromstring(desc.urdf)
    urdf_dir = desc.urdf_path.parent
    chain_links = set(desc.links)
    chain_joints = {j.name for j in desc.chain}
    drawn_along_frames = set(desc.arm_spheres.from_frames)
    next_origin = {j.parent: np.asarray(j.xyz, float) for j in desc.chain}
    out = ET.Element("robot", name=f"{desc.name}_arm")
    for element in source.findall("link"):
        name = element.get("name")
        if name not in chain_links:
            continue
        link = copy.deepcopy(element)
        for kind in ("visual", "collision"):
            for shape in list(link.findall(kind)):
                mesh = shape.find("geometry/mesh")
                if mesh is None:
                    continue
                path = resolve_mesh(mesh.get("filename", ""), urdf_dir)
                if path is None:
                    link.remove(shape)
                else:
                    mesh.set("filename", str(path.resolve()))
        if name in drawn_along_frames:
            _capsule(link, next_origin.get(name), desc.spec.arm.sphere_radius)
        out.append(link)
    for element in source.findall("joint"):
        if element.get("name") in chain_joints:
            out.append(copy.deepcopy(element))
    for element in out.iter():  # other tools' extensions (Drake's drake:acceleration) left out
        for key in [k for k in element.attrib if k.startswith("{")]:
            del element.attrib[key]
    ET.indent(out)
    return '<?xml version="1.0"?>\n' + ET.tostring(out, encoding="unicode") + "\n"
