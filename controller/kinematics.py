"""Kinematics of the whole robot: pinocchio for numbers, CasADi for the optimiser.

The robot is a robot description file (:mod:`controller.robot_description`, default: the Jackal
with the Jaco2 j2n6s300): its arm chain on its base, the tray in its tip link.

Conventions. Arm joint values ``q`` are the URDF's joint coordinates, rad, root to tip (for the
Jaco2, Kinova's physical angles). The base pose is ``(x, y, yaw)`` of ``base_link`` in the world
(m, m, rad), world z up. Positions are m and rotations are 3x3 matrices ``R_parent_child``.
Whole-body velocities of a diff-drive base are the nonholonomic inputs ``(v, omega, dq...)``:
forward speed of ``base_link`` (m/s), its yaw rate (rad/s), arm joint rates (rad/s).

Pinocchio holds a continuous joint as (cos, sin), so its nq exceeds nv: every conversion here maps
joints by name, never by index.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from sloshless.controller.base_motion import BaseMotion, integrate_twist
from sloshless.controller.robot_config import ArmMount, BaseConfig, RobotConfig, TrayConfig
from sloshless.controller.robot_description import (
    RobotDescription,
    default_robot_description,
    load_robot_description,
)
from sloshless.controller.urdf_builder import (
    BASE_LINK,
    TRAY_LINK,
    WHEEL_JOINTS,
    arm_link_names,
    build_urdf,
)
from sloshless.controller.urdf_chain import chain, chain_fk_casadi, homogeneous

SHIPPED_URDF = "sloshless_robot.urdf"
TRAY_FRAME = TRAY_LINK
#: The default robot's tip and root links (a model's own: ``RobotModel.ee_frame`` and
#: ``RobotModel.arm_base_frame``).
EE_FRAME = arm_link_names(default_robot_description())[default_robot_description().tip_link]
ARM_BASE_FRAME = arm_link_names(default_robot_description())[
    default_robot_description().root_link]


def shipped_urdf_path() -> Path:
    """Path of the URDF shipped for the default robot."""
    return Path(str(resources.files("sloshless.controller.data").joinpath(SHIPPED_URDF)))


def config_of_description(description: RobotDescription,
                          base: BaseConfig | None = None) -> RobotConfig:
    """The :class:`RobotConfig` of a robot description: the chassis box sized from the file's
    footprint, height and ground clearance (a fixed base has none: ``base``'s, unused), the wheels
    and masses of ``base`` (default: the Jackal's, :class:`BaseConfig`), the file's mount and its
    tray (``level_at_home`` as the rpy of ``T_tip_tray``), and ``robot_file`` naming the file."""
    base = base or BaseConfig()
    spec = description.spec
    if spec.base.footprint is not None:
        length, width = spec.base.footprint
        clearance = spec.base.ground_clearance
        # rounded to the nanometre: 0.290 - 0.040 is 0.24999999999999997 in floats, and that
        # last bit made the default robot's NMPC another compiled variant than the one of its
        # config (0.250), which the service builds: prepare did not prepare the service's
        height = round(spec.base.height - clearance, 9)
        base = base.model_copy(update={
            "chassis_size": (length, width, height),
            "chassis_bottom_z": clearance})
    roll, pitch, yaw = spec.arm.mount.rpy
    tray = spec.tray
    rpy = tray.rpy if tray.rpy is not None else tuple(
        float(v) for v in pin.rpy.matrixToRpy(description.T_tip_tray[:3, :3]))
    return RobotConfig(
        base=base, arm_mount=ArmMount(xyz=spec.arm.mount.xyz, roll=roll, pitch=pitch, yaw=yaw),
        tray=TrayConfig(size=tray.size, mass=tray.mass, xyz=tray.xyz, rpy=rpy),
        robot_file=description.source)


@lru_cache(maxsize=8)
def _description_at(path: str) -> RobotDescription:
    return load_robot_description(path)


def description_of_config(config: RobotConfig) -> RobotDescription:
    """The robot description a config's arm chain comes from (``config.robot_file``, loaded once
    per path; ``None``: the default robot)."""
    if config.robot_file is None:
        return default_robot_description()
    return _description_at(config.robot_file)


class RobotModel:
    """The robot's kinematics: the arm chain of a :class:`RobotDescription` on its base, with the
    mount, tray and base primitives of a :class:`RobotConfig`.

    Holds the URDF text, a pinocchio model of base (planar root joint) plus arm with the wheels
    locked, and CasADi functions of the same chain. The joint names, home posture and limits are
    the description's (root to tip, rad, rad/s, rad/s^2, rad/s^3).

    Args:
        robot: a robot description (its config made by :func:`config_of_description`), a config
            (its description: ``config.robot_file``, else the default robot), or ``None``: the
            default robot (:func:`default_robot_description`).
    """

    def __init__(self, robot: RobotConfig | RobotDescription | None = None) -> None:
        if robot is None:
            robot = default_robot_description()
        if isinstance(robot, RobotDescription):
            self.description = robot
            self.config = config_of_description(robot)
        else:
            self.config = robot
            self.description = description_of_config(robot)
        desc = self.description
        self.urdf = build_urdf(self.config, desc)
        names = arm_link_names(desc)
        #: The arm's root and tip links as this model's URDF names them.
        self.arm_base_frame = names[desc.root_link]
        self.ee_frame = names[desc.tip_link]
        self.joint_names: tuple[str, ...] = desc.joint_names
        self.continuous_joints: tuple[str, ...] = desc.continuous_joints
        self.base_kind: str = desc.base_kind
        full = pin.buildModelFromXML(self.urdf, pin.JointModelPlanar())
        locked = [full.getJointId(n) for n in WHEEL_JOINTS if full.existJointName(n)]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self.data = self.model.createData()
        self._arm_ids = [self.model.getJointId(n) for n in self.joint_names]
        self._root_id = self.model.getJointId("root_joint")
        fixed = pin.buildModelFromXML(self.urdf)
        self._arm_model = pin.buildReducedModel(
            fixed, [fixed.getJointId(n) for n in WHEEL_JOINTS if fixed.existJointName(n)],
            pin.neutral(fixed))
        self._arm_data = self._arm_model.createData()
        self._T_base_armbase = self._fixed_frame_pose(self.arm_base_frame)

    # ----------------------------------------------------------------- the description's numbers
    @property
    def home(self) -> np.ndarray:
        """The home posture, rad, root to tip."""
        return self.description.home

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits, rad (-inf for a continuous joint)."""
        return self.description.lower

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits, rad (+inf for a continuous joint)."""
        return self.description.upper

    @property
    def velocity_limits(self) -> np.ndarray:
        """|dq| limits, rad/s, root to tip."""
        return self.description.velocity_limits

    @property
    def acceleration_limits(self) -> np.ndarray:
        """|ddq| limits, rad/s^2, root to tip."""
        return self.description.acceleration_limits

    @property
    def jerk_limits(self) -> np.ndarray:
        """|dddq| limits, rad/s^3, root to tip."""
        return self.description.jerk_limits

    @property
    def continuous_mask(self) -> np.ndarray:
        """Per joint, root to tip: ``True`` where the joint has no position limits."""
        return np.array([j.continuous for j in self.description.joints])

    def _as_q(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        return self.description.arm_angles(q)

    @property
    def n_arm(self) -> int:
        """The arm's joint count (its joint rates in a command, its angles in a state)."""
        return len(self.joint_names)

    # ----------------------------------------------------------------- configuration vectors
    def _fixed_frame_pose(self, frame: str) -> np.ndarray:
        q = pin.neutral(self._arm_model)
        pin.framesForwardKinematics(self._arm_model, self._arm_data, q)
        return self._arm_data.oMf[self._arm_model.getFrameId(frame)].homogeneous.copy()

    def _fill_arm(self, model: pin.Model, qv: np.ndarray, q: np.ndarray) -> None:
        for name, value in zip(self.joint_names, q, strict=True):
            joint = model.joints[model.getJointId(name)]
            if joint.nq == 2:
                qv[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
            else:
                qv[joint.idx_q] = value

    def configuration(self, base_pose: Sequence[float], q: Sequence[float]) -> np.ndarray:
        """Pinocchio configuration vector of base pose ``(x, y, yaw)`` and arm angles ``q``."""
        qv = pin.neutral(self.model)
        x, y, yaw = (float(v) for v in base_pose)
        root = self.model.joints[self._root_id]
        qv[root.idx_q : root.idx_q + 4] = (x, y, np.cos(yaw), np.sin(yaw))
        self._fill_arm(self.model, qv, self._as_q(q))
        return qv

    def _arm_configuration(self, q: Sequence[float]) -> np.ndarray:
        qv = pin.neutral(self._arm_model)
        self._fill_arm(self._arm_model, qv, self._as_q(q))
        return qv

    # ----------------------------------------------------------------- numeric kinematics
    def arm_fk(self, q: Sequence[float], frame: str | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Pose ``(p, R)`` of ``frame`` (default: the tip link) in the arm's root link (m,
        rotation matrix)."""
        frame = frame or self.ee_frame
        pin.framesForwardKinematics(self._arm_model, self._arm_data, self._arm_configuration(q))
        T_base_frame = self._arm_data.oMf[self._arm_model.getFrameId(frame)].homogeneous
        T = np.linalg.solve(self._T_base_armbase, T_base_frame)
        return T[:3, 3].copy(), T[:3, :3].copy()

    def frame_pose(
        self, base_pose: Sequence[float], q: Sequence[float], frame: str = TRAY_FRAME
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pose ``(p, R)`` of ``frame`` in the world for base pose ``(x, y, yaw)`` and arm ``q``."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(base_pose, q))
        T = self.data.oMf[self.model.getFrameId(frame)]
        return T.translation.copy(), T.rotation.copy()

    def arm_reach(self) -> tuple[np.ndarray, float]:
        """``(shoulder, reach)``: the origin of the shoulder's (second joint's) link in
        ``base_link`` (m, in the home posture; the first joint turns about it) and the summed
        link offsets from there to the tray frame (m): no tray origin lies farther than
        ``reach`` from ``shoulder`` (an upper bound on the arm's reach, read from the URDF
        chain)."""
        joints = list(chain(self.urdf, BASE_LINK, TRAY_FRAME))
        names = [j.name for j in joints]
        i = names.index(self.joint_names[1])
        shoulder = self.link_poses((0.0, 0.0, 0.0), self.home)[joints[i].child][:3, 3]
        return np.array(shoulder, float), float(sum(np.linalg.norm(j.xyz) for j in joints[i + 1:]))

    def link_poses(self, base_pose: Sequence[float], q: Sequence[float]) -> dict[str, np.ndarray]:
        """World pose (4x4) of every link frame, by name (for the twin checks and the viewer)."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(base_pose, q))
        return {
            f.name: self.data.oMf[i].homogeneous.copy()
            for i, f in enumerate(self.model.frames)
            if f.type == pin.FrameType.BODY
        }

    def arm_jacobian(self, q: Sequence[float], frame: str | None = None) -> np.ndarray:
        """6 x n_arm geometric Jacobian of ``frame`` (default: the tip link) w.r.t. the arm
        joints, in the arm's root link.

        Rows: linear velocity (m/s) then angular velocity (rad/s) of the frame origin, expressed in
        the arm's root frame; columns: the joints, root to tip.
        """
        frame = frame or self.ee_frame
        m, d = self._arm_model, self._arm_data
        qv = self._arm_configuration(q)
        pin.computeJointJacobians(m, d, qv)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, m.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        cols = [m.joints[m.getJointId(n)].idx_v for n in self.joint_names]
        R = self._T_base_armbase[:3, :3].T
        J = J[:, cols]
        return np.vstack([R @ J[:3], R @ J[3:]])

    def manipulability(self, q: Sequence[float], frame: str | None = None) -> float:
        """det(J J^T) of the arm Jacobian (the seed's singularity measure, eq. 7e)."""
        J = self.arm_jacobian(q, frame)
        return float(np.linalg.det(J @ J.T))

    @property
    def n_base_inputs(self) -> int:
        """The base's velocity inputs: 2 ``(v, omega)`` for ``diff_drive``, 3 ``(vx, vy, omega)``
        for ``omni``, 0 for ``fixed``."""
        return self.base_motion.n

    @property
    def base_motion(self) -> BaseMotion:
        """How the base moves (:mod:`controller.base_motion`)."""
        return self.description.base_motion

    def whole_body_jacobian(
        self, base_pose: Sequence[float], q: Sequence[float], frame: str = TRAY_FRAME
    ) -> np.ndarray:
        """6 x (n_base_inputs + n_arm) world-aligned Jacobian of ``frame`` w.r.t. the base inputs
        (``(v, omega)`` of a diff-drive base, ``(vx, vy, omega)`` in base_link axes of an omni
        one, none of a fixed one) then the arm's joint rates.

        Rows: linear (m/s) then angular (rad/s) velocity of the frame origin in world axes. A
        diff-drive base's columns respect the nonholonomic constraint: no sideways velocity.
        """
        m, d = self.model, self.data
        qv = self.configuration(base_pose, q)
        pin.computeJointJacobians(m, d, qv)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, m.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        root_v = m.joints[self._root_id].idx_v  # planar: (vx_local, vy_local, omega)
        base = {"diff_drive": [root_v, root_v + 2], "omni": [root_v, root_v + 1, root_v + 2],
                "fixed": []}[self.base_kind]
        cols = base + [m.joints[m.getJointId(n)].idx_v for n in self.joint_names]
        return J[:, cols]

    # ----------------------------------------------------------------- symbolic kinematics
    def _joint_values(self, q: ca.SX) -> dict[str, ca.SX]:
        return dict(zip(self.joint_names, ca.vertsplit(q), strict=True))

    def casadi_arm_fk(self, frame: str | None = None) -> ca.Function:
        """CasADi function ``q (n_arm) -> (p (3), R (3x3))`` of ``frame`` (default: the tip
        link) in the arm's root link."""
        frame = frame or self.ee_frame
        q = ca.SX.sym("q", self.n_arm)
        joints = chain(self.urdf, self.arm_base_frame, frame)
        T = chain_fk_casadi(joints, self._joint_values(q))
        return ca.Function(f"arm_fk_{frame}", [q], [T[:3, 3], T[:3, :3]], ["q"], ["p", "R"])

    def casadi_world_fk(self, frame: str = TRAY_FRAME) -> ca.Function:
        """CasADi function ``(base (3), q (n_arm)) -> (p (3), R (3x3))`` of ``frame`` in the
        world."""
        base = ca.SX.sym("base", 3)
        q = ca.SX.sym("q", self.n_arm)
        c, s = ca.cos(base[2]), ca.sin(base[2])
        R_wb = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        T_wb = homogeneous(R_wb, ca.vertcat(base[0], base[1], 0))
        joints = chain(self.urdf, BASE_LINK, frame)
        T = T_wb @ chain_fk_casadi(joints, self._joint_values(q))
        return ca.Function(
            f"world_fk_{frame}", [base, q], [T[:3, 3], T[:3, :3]], ["base", "q"], ["p", "R"]
        )

    def casadi_manipulability(self, frame: str | None = None) -> ca.Function:
        """CasADi function ``q -> det(J J^T)`` with J the 6 x n_arm geometric Jacobian in the
        arm's root link."""
        q = ca.SX.sym("q", self.n_arm)
        p, R = self.casadi_arm_fk(frame)(q)
        Jv = ca.jacobian(p, q)
        # Angular part: omega^ = dR/dt R^T, so column i of J_w is vee(dR/dq_i R^T).
        cols = []
        for i in range(self.n_arm):
            W = ca.jacobian(ca.vec(R), q[i])
            S = ca.reshape(W, 3, 3) @ R.T
            cols.append(ca.vertcat(S[2, 1], S[0, 2], S[1, 0]))
        J = ca.vertcat(Jv, ca.horzcat(*cols))
        return ca.Function("manipulability", [q], [ca.det(J @ J.T)], ["q"], ["w"])


@lru_cache(maxsize=1)
def default_model() -> RobotModel:
    """The robot model of the shipped configuration (cached)."""
    return RobotModel()


def arm_fk(q: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics of the default robot's arm: its tip link in its root link.

    Args:
        q: the arm's joint angles, rad, root to tip.

    Returns:
        ``(p, R)``: position (3,) in m and rotation matrix (3, 3).
    """
    return default_model().arm_fk(q, EE_FRAME)


def manipulability(q: Sequence[float] | np.ndarray) -> float:
    """det(J J^T) of the arm's end-effector Jacobian at ``q`` (seed eq. 7e)."""
    return default_model().manipulability(q, EE_FRAME)


def integrate_unicycle(pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact pose ``(x, y, yaw)`` (world, m, m, rad) after ``dt`` s at constant forward speed
    ``v`` (m/s) and yaw rate ``omega`` (rad/s): a circular arc, or straight
    (:func:`controller.base_motion.integrate_twist` without sideways speed)."""
    return integrate_twist(pose, v, 0.0, omega, dt)


def damped_least_squares(J: np.ndarray, twist: np.ndarray, damping: float) -> np.ndarray:
    """Joint rates ``J^T (J J^T + damping^2 I)^-1 twist`` that best give ``twist`` through the
    Jacobian ``J`` (m x n) near a singularity too: the damped least-squares inverse, ``damping``
    in the Jacobian's units (m, rad).

    Raises:
        numpy.linalg.LinAlgError: ``J J^T + damping^2 I`` is singular (``damping`` 0).
    """
    return J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(J.shape[0]), twist)


def rotation_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of a rotation matrix."""
    quat = pin.Quaternion(np.asarray(R, float))
    return np.array([quat.w, quat.x, quat.y, quat.z])
