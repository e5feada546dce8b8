"""Payload objects as free pybullet rigid bodies, and their mass properties.

Frames: an object's frame has its origin at the centre of its base, z along its axis, x and y
along the tray's when it was spawned (SI units). A body carries the object and *all* of its
water: the sloshing mass ``m1`` of the water model is included rigidly at its calm position, and
:mod:`sims.water` applies, on top, only the difference between the pendulum's true force and that
rigid share (an added-mass split: the explicit coupling then never feeds the container's own
acceleration back with a full step of lag, which would be unstable for a light cup with much
sloshing water).

Shapes: a cylinder (cup, glass, bottle, saucer; a container of water is a thin wall of the
object's mass plus its water) or a box, each a solid of the object's own mass at its
``com_height`` otherwise (:meth:`controller.payload.PayloadObject.inertia`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import PayloadObject
from sloshless.controller.slosh import SloshParams
from sloshless.sims.bullet import BulletClient, cross3, quat_xyzw_from_rotation, rows_from_quat_xyzw


@dataclass(frozen=True)
class CupMassProperties:
    """Rigid-body mass properties of an object (+ water at rest), object frame.

    Attributes:
        mass: object plus all water, kg.
        com_height: centre of mass above the base, on the axis, m.
        inertia_diag: principal inertia about the centre of mass (Ixx, Iyy, Izz), kg m^2.
    """

    mass: float
    com_height: float
    inertia_diag: tuple[float, float, float]


def mass_properties(cup: CupConfig, slosh: SloshParams | None,
                    wall_com_height: float | None = None) -> CupMassProperties:
    """Mass properties of a container body.

    The container is a thin cylindrical wall (radius R, height H; its centre of mass at
    ``wall_com_height``, default H / 2). With a slosh model the rigid water
    (``slosh.rigid_mass``, at ``slosh.rigid_com_height``) is a solid cylinder of the fill height
    and the sloshing mass a point at its calm position; without one all the water is a solid
    cylinder centred at half the fill height. Either way the centre of mass is that of the
    container and calm water.
    """
    R, H, h = cup.radius, cup.height, cup.fill_height
    zc = H / 2 if wall_com_height is None else wall_com_height
    parts: list[tuple[float, float, float, float]] = [  # (mass, z, Ixx_own, Izz_own)
        (cup.mass, zc, cup.mass * (R**2 / 2 + H**2 / 12), cup.mass * R**2)
    ]
    if slosh is not None:
        m0 = slosh.rigid_mass
        parts.append((m0, slosh.rigid_com_height, m0 * (R**2 / 4 + h**2 / 12), m0 * R**2 / 2))
        parts.append((slosh.slosh_mass, slosh.bob_rest_height, 0.0, 0.0))
    elif cup.water_mass > 0:
        mw = cup.water_mass
        parts.append((mw, h / 2, mw * (R**2 / 4 + h**2 / 12), mw * R**2 / 2))
    mass = sum(p[0] for p in parts)
    z_com = sum(p[0] * p[1] for p in parts) / mass
    ixx = sum(p[2] + p[0] * (p[1] - z_com) ** 2 for p in parts)
    izz = sum(p[3] for p in parts)
    return CupMassProperties(mass, z_com, (ixx, ixx, izz))


def object_mass_properties(obj: PayloadObject, slosh: SloshParams | None) -> CupMassProperties:
    """Mass properties of a payload object's body (water included; see module notes)."""
    if obj.fill_height is not None:  # a container (of water, or empty)
        return mass_properties(obj.as_cup(), slosh, obj.own_com_height)
    inertia = obj.inertia()
    return CupMassProperties(obj.total_mass, obj.com_height_total,
                             (float(inertia[0, 0]), float(inertia[1, 1]), float(inertia[2, 2])))


class ObjectBody:
    """One payload object in one pybullet world.

    Args:
        client: the pybullet client.
        obj: the object (shape, size).
        props: its mass properties (:func:`object_mass_properties`).
        friction: the body's lateral friction coefficient (pybullet multiplies the two bodies'
            coefficients at a contact; see :class:`sims.twin.Twin`).
        p_world_obj: position of the object frame origin (base centre), m.
        R_world_obj: orientation of the object frame.
    """

    def __init__(self, client: BulletClient, obj: PayloadObject, props: CupMassProperties,
                 friction: float, p_world_obj: np.ndarray, R_world_obj: np.ndarray) -> None:
        self.client = client
        self.obj = obj
        self.props = props
        self.height = obj.height_m
        self.p_obj_com = np.array([0.0, 0.0, props.com_height])
        if obj.shape == "cylinder":
            shape = client.createCollisionShape(
                client.GEOM_CYLINDER, radius=obj.radius, height=obj.height,
                collisionFramePosition=[0.0, 0.0, obj.height / 2],
            )
        else:
            sx, sy, sz = obj.size
            shape = client.createCollisionShape(
                client.GEOM_BOX, halfExtents=[sx / 2, sy / 2, sz / 2],
                collisionFramePosition=[0.0, 0.0, sz / 2],
            )
        # createMultiBody takes the *link* frame pose; getBasePositionAndOrientation reports the
        # inertial frame (the centre of mass).
        self.body = client.createMultiBody(
            baseMass=props.mass, baseCollisionShapeIndex=shape, baseVisualShapeIndex=-1,
            basePosition=list(map(float, p_world_obj)),
            baseOrientation=quat_xyzw_from_rotation(R_world_obj),
            baseInertialFramePosition=self.p_obj_com.tolist(),
        )
        client.changeDynamics(
            self.body, -1, lateralFriction=float(friction), spinningFriction=0.0,
            rollingFriction=0.0, restitution=0.0, localInertiaDiagonal=list(props.inertia_diag),
            linearDamping=0.0, angularDamping=0.0, frictionAnchor=1,
        )
        self._com_height = props.com_height
        self._weight = [0.0, 0.0, -props.mass * 9.81]
        self._gravity = 9.81

    def remove(self) -> None:
        """Take the object out of the world."""
        self.client.removeBody(self.body)

    def pose(self) -> tuple[tuple[float, float, float], tuple[float, ...],
                            tuple[float, float, float]]:
        """``(p_world_obj, R_world_obj, p_world_com)`` in plain floats (the hot path): object frame
        origin (m), orientation as nine row-major floats (:func:`sims.bullet.rotation_of_rows`
        makes the matrix), and centre of mass (m)."""
        p_com, quat_xyzw = self.client.getBasePositionAndOrientation(self.body)
        R = rows_from_quat_xyzw(quat_xyzw)
        h = self._com_height  # p_obj_com = (0, 0, h): R p_obj_com is h times R's third column
        return (p_com[0] - R[2] * h, p_com[1] - R[5] * h, p_com[2] - R[8] * h), R, p_com

    def velocity(self, R_world_obj: tuple[float, ...]) -> tuple[tuple[float, float, float],
                                                                tuple[float, float, float]]:
        """``(v_world_obj, omega_world)``: velocity of the object frame origin (m/s) and angular
        velocity (rad/s), world axes, from the orientation as nine row-major floats."""
        v_com, omega = self.client.getBaseVelocity(self.body)
        h = self._com_height
        rx, ry, rz = -(R_world_obj[2] * h), -(R_world_obj[5] * h), -(R_world_obj[8] * h)
        wx, wy, wz = omega
        return (v_com[0] + (wy * rz - wz * ry), v_com[1] + (wz * rx - wx * rz),
                v_com[2] + (wx * ry - wy * rx)), omega

    def set_velocity(self, v_world_obj: np.ndarray, omega_world: np.ndarray,
                     R_world_obj: np.ndarray) -> None:
        """Set the velocity of the object frame origin (m/s) and the angular velocity (rad/s)."""
        v_com = v_world_obj + cross3(omega_world, R_world_obj @ self.p_obj_com)
        self.client.resetBaseVelocity(self.body, list(map(float, v_com)),
                                      list(map(float, omega_world)))

    def apply_weight(self, p_world_com: Sequence[float], gravity: float) -> None:
        """Apply the body's weight (``mass * gravity`` down, N) at its centre of mass (m, three
        floats), this step."""
        if gravity != self._gravity:
            self._weight[2] = -self.props.mass * gravity
            self._gravity = gravity
        self.client.applyExternalForce(self.body, -1, self._weight, p_world_com,
                                       self.client.WORLD_FRAME)

    def apply_force(self, F_world: Sequence[float], p_world: Sequence[float]) -> None:
        """Apply ``F_world`` (N, world axes, three floats) at the world point ``p_world`` (m),
        this step."""
        self.client.applyExternalForce(self.body, -1, F_world, p_world, self.client.WORLD_FRAME)
