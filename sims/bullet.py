"""Small pybullet helpers: the one place the twin meets pybullet's conventions.

pybullet orders quaternions ``xyzw`` (here always in variables named ``quat_xyzw``); the rest of
the project uses ``wxyz``. pybullet's base position is that of the base's *inertial* frame, not
of its link frame; the helpers here convert. Joints are found by name, never by index.
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pybullet

#: Mass (kg) and inertia (kg m^2) given to links the URDF leaves without an inertial, so that
#: pybullet neither prints a warning per link on stdout nor invents 1 kg.
_PLACEHOLDER_MASS = 0.01
_PLACEHOLDER_INERTIA = 1e-6


class BulletClient:
    """One headless (DIRECT) pybullet world of its own, so several twins can coexist.

    ``client.fn(...)`` calls ``pybullet.fn(..., physicsClientId=client.id)``; the bound function is
    cached on first use (pybullet_utils' wrapper rebuilds it on every call, which costs more than
    many of the calls themselves). Constants (``client.WORLD_FRAME``) pass through.
    """

    def __init__(self) -> None:
        self.id = pybullet.connect(pybullet.DIRECT)

    def __getattr__(self, name: str) -> Any:
        attr = getattr(pybullet, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self.id)
            setattr(self, name, attr)
        return attr

    def disconnect(self) -> None:
        """Close the world (idempotent)."""
        if self.id >= 0:
            pybullet.disconnect(physicsClientId=self.id)
            self.id = -1


def connect() -> BulletClient:
    """A new headless pybullet world."""
    return BulletClient()


def urdf_for_bullet(urdf: str) -> str:
    """``urdf`` with a small inertial added to every link that has none (see module notes)."""
    root = ET.fromstring(urdf)
    for link in root.iter("link"):
        if link.find("inertial") is None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(inertial, "mass", value=f"{_PLACEHOLDER_MASS}")
            i = f"{_PLACEHOLDER_INERTIA}"
            ET.SubElement(inertial, "inertia", ixx=i, ixy="0", ixz="0", iyy=i, iyz="0", izz=i)
    return ET.tostring(root, encoding="unicode")


def joint_indices(client: BulletClient, body: int) -> dict[str, int]:
    """Joint name -> pybullet joint index (= index of the joint's child link)."""
    return {
        client.getJointInfo(body, j)[1].decode(): j for j in range(client.getNumJoints(body))
    }


def link_indices(client: BulletClient, body: int) -> dict[str, int]:
    """Link name -> pybullet link index (-1 for the base link)."""
    out = {client.getBodyInfo(body)[0].decode(): -1}
    for j in range(client.getNumJoints(body)):
        out[client.getJointInfo(body, j)[12].decode()] = j
    return out


def cross3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (``numpy.cross`` costs ~20x more on tiny arrays)."""
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]])


def frame_velocity(link_state) -> tuple[float, float, float]:
    """Velocity (m/s, world axes) of a link's *frame* origin from its ``getLinkState(s)`` entry
    (taken with ``computeLinkVelocity=1``), whose linear velocity is that of the link's centre of
    mass: ``v_com + omega x (p_frame - p_com)``, in plain floats (the hot path)."""
    (cx, cy, cz), (fx, fy, fz) = link_state[0], link_state[4]
    (vx, vy, vz), (wx, wy, wz) = link_state[6], link_state[7]
    rx, ry, rz = fx - cx, fy - cy, fz - cz
    return vx + (wy * rz - wz * ry), vy + (wz * rx - wx * rz), vz + (wx * ry - wy * rx)


def norm3(x: float, y: float, z: float) -> float:
    """Length of a 3-vector given as floats (bit for bit ``numpy.linalg.norm`` of it)."""
    return math.sqrt(x * x + y * y + z * z)


def quat_xyzw_to_wxyz(quat_xyzw) -> np.ndarray:
    """pybullet ``[x, y, z, w]`` -> ``[w, x, y, z]``."""
    x, y, z, w = quat_xyzw
    return np.array([w, x, y, z], dtype=float)


def rotation_from_quat_xyzw(quat_xyzw) -> np.ndarray:
    """Rotation matrix (3x3) of a pybullet quaternion ``[x, y, z, w]``."""
    return np.array(pybullet.getMatrixFromQuaternion(quat_xyzw), dtype=float).reshape(3, 3)


def rows_from_quat_xyzw(quat_xyzw) -> tuple[float, ...]:
    """The same rotation as nine floats, row-major (``R[i][j]`` is entry ``3 i + j``)."""
    return pybullet.getMatrixFromQuaternion(quat_xyzw)


def rotation_of_rows(rows: tuple[float, ...]) -> np.ndarray:
    """The 3x3 matrix of nine row-major floats (:func:`rows_from_quat_xyzw`)."""
    return np.array(rows, dtype=float).reshape(3, 3)


def rotate_t(rows: tuple[float, ...], x: float, y: float, z: float
             ) -> tuple[float, float, float]:
    """``R^T (x, y, z)`` for ``R`` given as nine row-major floats (bit for bit ``R.T @ v``)."""
    return (rows[0] * x + rows[3] * y + rows[6] * z, rows[1] * x + rows[4] * y + rows[7] * z,
            rows[2] * x + rows[5] * y + rows[8] * z)


def quat_xyzw_from_rotation(R: np.ndarray) -> list[float]:
    """pybullet quaternion ``[x, y, z, w]`` of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x = 0.25 * s, (R[2, 1] - R[1, 2]) / s
        y, z = (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x = (R[2, 1] - R[1, 2]) / s, 0.25 * s
        y, z = (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s
        y, z = 0.25 * s, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s
        y, z = (R[1, 2] + R[2, 1]) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return [x / n, y / n, z / n, w / n]


def yaw_quat_xyzw(yaw: float) -> list[float]:
    """pybullet quaternion of a rotation by ``yaw`` rad about world z."""
    return [0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]
