"""Collision spheres of an arm, generated from its URDF.

Each link of the chain is covered by spheres fixed in its frame:

- from its ``<collision>`` geometry where it can be read: a sphere is itself; a cylinder or a
  capsule (length along its z) is cut into pieces no longer than twice its radius, one sphere
  around each (radius sqrt(r^2 + (h/2)^2) for a piece of length h; a capsule also gets its two
  cap centres); a box is cut along its longest side into ceil(longest / second longest) pieces,
  one sphere through each piece's corners; a mesh is covered as its bounding box (trimesh loads
  it, ``scale`` applied);
- else (no collision element, or a mesh that cannot be found or loaded) from the link frames:
  spheres of ``radius`` from the link's origin to the next link's (the child joint's origin),
  no more than ``radius`` apart; a link of no length gets one sphere at its origin where it has
  unreadable geometry, none where it has no geometry at all (a bare frame such as a tool flange:
  the tray and its payload are covered by their own sphere).

Every sphere covers its piece completely (a point of the piece is inside a sphere), so the spheres
are conservative. SI units: m.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sloshless.controller.urdf_chain import UrdfJoint, rpy_matrix


@dataclass(frozen=True)
class LinkSphere:
    """A sphere fixed in a link frame.

    Attributes:
        name: what it covers (``link/collision0/1``, ``link/segment/0``).
        frame: the link frame.
        offset: its centre in that frame, m.
        radius: m.
    """

    name: str
    frame: str
    offset: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class SphereCover:
    """The spheres of an arm and where they came from.

    Attributes:
        spheres: every sphere, root link first.
        from_geometry: links covered from their collision geometry.
        from_frames: links covered along their frames (no readable geometry).
        missing_meshes: mesh filenames that could not be found or loaded.
    """

    spheres: tuple[LinkSphere, ...]
    from_geometry: tuple[str, ...]
    from_frames: tuple[str, ...]
    missing_meshes: tuple[str, ...]


def _floats(text: str | None, default: Sequence[float]) -> np.ndarray:
    if not text:
        return np.asarray(default, float)
    return np.asarray([float(v) for v in text.split()], float)


def segment_spheres(start: np.ndarray, end: np.ndarray, radius: float, pad: float = 0.0
                    ) -> list[tuple[np.ndarray, float]]:
    """Spheres covering the solid of points within ``radius`` of the pieces of the segment
    ``start``-``end`` (m): the segment cut into n pieces of length h <= 2 ``radius``, one sphere
    at each piece's middle of radius sqrt(radius^2 + (h/2)^2) + ``pad``."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(end - start))
    n = max(1, math.ceil(length / (2.0 * radius) - 1e-9))
    h = length / n
    r = math.sqrt(radius**2 + (h / 2) ** 2) + pad
    return [(start + (end - start) * (i + 0.5) / n, r) for i in range(n)]


def box_spheres(size: Sequence[float]) -> list[tuple[np.ndarray, float]]:
    """Spheres covering a box of side lengths ``size`` (m) centred at the origin: cut along its
    longest side into ceil(longest / second longest) pieces, each in the sphere through its
    corners."""
    size = np.asarray(size, float)
    axis = int(np.argmax(size))
    ordered = np.sort(size)[::-1]
    n = max(1, math.ceil(ordered[0] / max(ordered[1], 1e-9) - 1e-9))
    piece = size.copy()
    piece[axis] = size[axis] / n
    r = float(np.linalg.norm(piece) / 2)
    out = []
    for i in range(n):
        c = np.zeros(3)
        c[axis] = -size[axis] / 2 + piece[axis] * (i + 0.5)
        out.append((c, r))
    return out


def resolve_mesh(filename: str, urdf_dir: Path) -> Path | None:
    """The file a URDF mesh ``filename`` names, or ``None`` where it is not found.

    ``file://`` paths are taken as they are (relative ones from the URDF's folder);
    ``package://PKG/rest`` is looked for as ``PKG/rest`` in the URDF's folder and each folder
    above it, and under each entry of ``ROS_PACKAGE_PATH``; a plain path is relative to the URDF.
    """
    if filename.startswith("file://"):
        path = Path(filename[len("file://"):])
        path = path if path.is_absolute() else urdf_dir / path
        return path if path.is_file() else None
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        package, _, inner = rest.partition("/")
        roots = [urdf_dir, *urdf_dir.resolve().parents]
        roots += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
        for root in roots:
            if root.name == package and (root / inner).is_file():
                return root / inner
            if (root / package / inner).is_file():
                return root / package / inner
        return None
    path = Path(filename)
    path = path if path.is_absolute() else urdf_dir / path
    return path if path.is_file() else None


def _mesh_bounds(path: Path) -> np.ndarray | None:
    """The (2, 3) axis-aligned bounds of the mesh file, or ``None`` where trimesh cannot load it."""
    try:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh", skip_materials=True)
        bounds = np.asarray(mesh.bounds, float)
    except Exception:  # noqa: BLE001 - any loader failure means "not readable"
        return None
    if bounds.shape != (2, 3) or not np.all(np.isfinite(bounds)):
        return None
    return bounds


def _geometry_spheres(collision: ET.Element, urdf_dir: Path, missing: list[str]
                      ) -> list[tuple[np.ndarray, float]] | None:
    """Spheres (in the link frame) of one ``<collision>`` element; ``None`` where its geometry
    cannot be read (a missing or unreadable mesh, an unknown shape)."""
    origin = collision.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0))
    R = rpy_matrix(_floats(origin.get("rpy") if origin is not None else None, (0, 0, 0)))
    geometry = collision.find("geometry")
    shape = next(iter(geometry), None) if geometry is not None else None
    if shape is None:
        return None
    local: list[tuple[np.ndarray, float]]
    if shape.tag == "sphere":
        local = [(np.zeros(3), float(shape.get("radius")))]
    elif shape.tag in ("cylinder", "capsule"):
        r, length = float(shape.get("radius")), float(shape.get("length"))
        ends = (np.array([0, 0, -length / 2]), np.array([0, 0, length / 2]))
        local = segment_spheres(*ends, r)
        if shape.tag == "capsule":
            local += [(ends[0], r), (ends[1], r)]
    elif shape.tag == "box":
        local = box_spheres(_floats(shape.get("size"), (0, 0, 0)))
    elif shape.tag == "mesh":
        filename = shape.get("filename", "")
        path = resolve_mesh(filename, urdf_dir)
        bounds = _mesh_bounds(path) if path is not None else None
        if bounds is None:
            missing.append(filename)
            return None
        scale = _floats(shape.get("scale"), (1, 1, 1))
        lo, hi = np.minimum(bounds[0] * scale, bounds[1] * scale), np.maximum(
            bounds[0] * scale, bounds[1] * scale)
        centre = (lo + hi) / 2
        local = [(centre + c, r) for c, r in box_spheres(np.maximum(hi - lo, 1e-4))]
    else:
        return None
    return [(xyz + R @ c, r) for c, r in local]


def cover_chain(urdf: ET.Element, chain: Sequence[UrdfJoint], root_link: str, urdf_dir: Path,
                radius: float) -> SphereCover:
    """Spheres of every link from ``root_link`` along ``chain`` (module docstring).

    Args:
        urdf: the parsed URDF (its ``<robot>`` element).
        chain: the joints from ``root_link`` to the tip, in order.
        root_link: the chain's first link.
        urdf_dir: the URDF's folder (mesh paths are relative to it).
        radius: radius of the spheres along a link without readable geometry, m.
    """
    links = {el.get("name"): el for el in urdf.findall("link")}
    names = [root_link, *(j.child for j in chain)]
    next_origin = {j.parent: np.asarray(j.xyz, float) for j in chain}
    spheres: list[LinkSphere] = []
    from_geometry, from_frames, missing = [], [], []
    for name in names:
        element = links.get(name)
        collisions = list(element.iter("collision")) if element is not None else []
        parts = [_geometry_spheres(c, urdf_dir, missing) for c in collisions]
        readable = [p for p in parts if p is not None]
        if parts and len(readable) == len(parts):
            from_geometry.append(name)
            for i, part in enumerate(readable):
                for k, (c, r) in enumerate(part):
                    spheres.append(LinkSphere(f"{name}/collision{i}/{k}", name,
                                              tuple(float(v) for v in c), float(r)))
            continue
        # What could be read stays; the link's segment is covered along its frame as well.
        for i, part in enumerate(readable):
            for k, (c, r) in enumerate(part):
                spheres.append(LinkSphere(f"{name}/collision{i}/{k}", name,
                                          tuple(float(v) for v in c), float(r)))
        end = next_origin.get(name)
        if end is None or float(np.linalg.norm(end)) < 1e-6:
            if collisions:  # geometry there but unreadable: a sphere at the link's origin
                from_frames.append(name)
                spheres.append(LinkSphere(f"{name}/segment/0", name, (0.0, 0.0, 0.0), radius))
            continue  # a bare frame (no geometry, no length): nothing to cover
        from_frames.append(name)
        n = max(1, math.ceil(float(np.linalg.norm(end)) / radius - 1e-9))
        for k in range(n + 1):
            c = end * k / n
            spheres.append(LinkSphere(f"{name}/segment/{k}", name,
                                      tuple(float(v) for v in c), radius))
    return SphereCover(tuple(spheres), tuple(from_geometry), tuple(from_frames),
                       tuple(dict.fromkeys(missing)))


def body_spheres(footprint: Sequence[float], height: float, ground_clearance: float,
                 frame: str = "base_link") -> tuple[LinkSphere, ...]:
    """Spheres covering a base's body: the box ``footprint`` (length, width) by ``height -
    ground_clearance``, centred on ``frame``'s z axis, between ``ground_clearance`` and
    ``height`` above the ground (m)."""
    size = (float(footprint[0]), float(footprint[1]), float(height - ground_clearance))
    z = (height + ground_clearance) / 2
    return tuple(LinkSphere(f"base/{i}", frame, (float(c[0]), float(c[1]), float(c[2] + z)),
                            float(r))
                 for i, (c, r) in enumerate(box_spheres(size)))
