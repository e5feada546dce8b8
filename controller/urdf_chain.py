"""Read a kinematic chain out of a URDF and build its forward kinematics in CasADi.

The chain is read from the URDF text itself (joint origins, axes, types), so the symbolic model is
the same robot that pinocchio, pybullet and viser load. Only fixed, revolute and continuous joints
are supported (all this robot's arm has).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as the URDF writes it.

    Attributes:
        name: joint name.
        kind: ``fixed``, ``revolute`` or ``continuous``.
        parent: parent link.
        child: child link.
        xyz: origin translation in the parent frame, m.
        rpy: origin roll-pitch-yaw in the parent frame, rad.
        axis: unit rotation axis in the joint frame.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]


def _floats(text: str | None, default: str) -> tuple[float, float, float]:
    values = tuple(float(v) for v in (text or default).split())
    if len(values) != 3:
        raise ValueError(f"expected three numbers, got {text!r}")
    return values  # type: ignore[return-value]


def parse_joints(urdf: str) -> dict[str, UrdfJoint]:
    """All joints of a URDF (the ``<robot>`` element's own), keyed by child link name."""
    root = ET.fromstring(urdf)
    joints: dict[str, UrdfJoint] = {}
    for el in root.findall("joint"):  # not the <joint> names inside <transmission>
        origin = el.find("origin")
        axis = el.find("axis")
        joint = UrdfJoint(
            name=el.attrib["name"],
            kind=el.attrib["type"],
            parent=el.find("parent").attrib["link"],
            child=el.find("child").attrib["link"],
            xyz=_floats(origin.get("xyz") if origin is not None else None, "0 0 0"),
            rpy=_floats(origin.get("rpy") if origin is not None else None, "0 0 0"),
            axis=_floats(axis.get("xyz") if axis is not None else None, "1 0 0"),
        )
        joints[joint.child] = joint
    return joints


def chain(urdf: str, root: str, tip: str) -> list[UrdfJoint]:
    """The joints from link ``root`` down to link ``tip``, in order."""
    by_child = parse_joints(urdf)
    out: list[UrdfJoint] = []
    link = tip
    while link != root:
        if link not in by_child:
            raise ValueError(f"link {tip!r} is not below link {root!r} in this URDF")
        joint = by_child[link]
        out.append(joint)
        link = joint.parent
    return out[::-1]


def rpy_matrix(rpy, lib=np):
    """Rotation matrix of URDF roll-pitch-yaw (fixed axes x, y, z): Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = lib.cos(r), lib.sin(r), lib.cos(p), lib.sin(p), lib.cos(y), lib.sin(y)
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    if lib is np:
        return np.array(rows, dtype=float)
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def axis_angle_casadi(axis: tuple[float, float, float], angle) -> ca.SX:
    """Rodrigues rotation about a constant unit ``axis`` by a symbolic ``angle`` (rad)."""
    k = np.asarray(axis, float)
    k = k / np.linalg.norm(k)
    K = ca.DM([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


def homogeneous(R, p):
    """4x4 homogeneous transform (CasADi) from rotation ``R`` (3x3) and translation ``p`` (3)."""
    top = ca.horzcat(R, ca.reshape(p, 3, 1))
    return ca.vertcat(top, ca.DM([[0, 0, 0, 1]]))


def chain_fk_casadi(joints: list[UrdfJoint], q: dict[str, ca.SX]) -> ca.SX:
    """Symbolic transform ``T_root_tip`` of a chain; ``q`` maps moving joint names to angles."""
    T = ca.SX.eye(4)
    for joint in joints:
        T = T @ homogeneous(ca.DM(rpy_matrix(joint.rpy)), ca.DM(joint.xyz))
        if joint.kind in ("revolute", "continuous"):
            T = T @ homogeneous(axis_angle_casadi(joint.axis, q[joint.name]), ca.DM.zeros(3))
        elif joint.kind != "fixed":
            raise ValueError(f"joint {joint.name!r}: type {joint.kind!r} is not supported")
    return T
