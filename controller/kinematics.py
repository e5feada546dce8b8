"""Kinematics of the whole robot: pinocchio for numbers, CasADi for the optimiser.

Conventions. Arm joint values ``q`` are Kinova's physical angles, rad, ordered joint 1..6. The base
pose is ``(x, y, yaw)`` of ``base_link`` in the world (m, m, rad), world z up. Positions are m and
rotations are 3x3 matrices ``R_parent_child``. Whole-body velocities are the nonholonomic inputs
``(v, omega, dq1..dq6)``: forward speed of ``base_link`` (m/s), its yaw rate (rad/s), arm joint
rates (rad/s).

Pinocchio holds a continuous joint as (cos, sin), so the arm alone has nq = 10 and nv = 6: every
conversion here maps joints by name, never by index.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from controller import kinova_j2n6s300 as kin
from controller.robot_config import RobotConfig, default_robot_config
from controller.urdf_builder import BASE_LINK, TRAY_LINK, WHEEL_JOINTS, build_urdf
from controller.urdf_chain import chain, chain_fk_casadi, homogeneous

SHIPPED_URDF = "sloshless_robot.urdf"
EE_FRAME = kin.EE_LINK
TRAY_FRAME = TRAY_LINK
ARM_BASE_FRAME = kin.BASE_LINK


def shipped_urdf_path() -> Path:
    """Path of the URDF shipped for the default robot config."""
    return Path(str(resources.files("controller.data").joinpath(SHIPPED_URDF)))


def _as_q(q: Sequence[float] | np.ndarray) -> np.ndarray:
    arr = np.asarray(q, dtype=float).reshape(-1)
    if arr.shape != (6,):
        raise ValueError(f"expected 6 arm joint angles, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("arm joint angles must be finite")
    return arr


class RobotModel:
    """The robot's kinematics for one :class:`RobotConfig`.

    Holds the URDF text, a pinocchio model of base (planar root joint) plus arm with the wheels
    locked, and CasADi functions of the same chain.
    """

    def __init__(self, config: RobotConfig | None = None) -> None:
        self.config = config or default_robot_config()
        self.urdf = build_urdf(self.config)
        full = pin.buildModelFromXML(self.urdf, pin.JointModelPlanar())
        locked = [full.getJointId(n) for n in WHEEL_JOINTS]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        self.data = self.model.createData()
        self._arm_ids = [self.model.getJointId(n) for n in kin.ARM_JOINTS]
        self._root_id = self.model.getJointId("root_joint")
        fixed = pin.buildModelFromXML(self.urdf)
        self._arm_model = pin.buildReducedModel(
            fixed, [fixed.getJointId(n) for n in WHEEL_JOINTS], pin.neutral(fixed)
        )
        self._arm_data = self._arm_model.createData()
        self._T_base_armbase = self._fixed_frame_pose(ARM_BASE_FRAME)

    @property
    def n_arm(self) -> int:
        """The arm's joint count (its joint rates in a command, its angles in a state)."""
        return len(self._arm_ids)

    # ----------------------------------------------------------------- configuration vectors
    def _fixed_frame_pose(self, frame: str) -> np.ndarray:
        q = pin.neutral(self._arm_model)
        pin.framesForwardKinematics(self._arm_model, self._arm_data, q)
        return self._arm_data.oMf[self._arm_model.getFrameId(frame)].homogeneous.copy()

    def _fill_arm(self, model: pin.Model, qv: np.ndarray, q: np.ndarray) -> None:
        for name, value in zip(kin.ARM_JOINTS, q, strict=True):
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
        self._fill_arm(self.model, qv, _as_q(q))
        return qv

    def _arm_configuration(self, q: Sequence[float]) -> np.ndarray:
        qv = pin.neutral(self._arm_model)
        self._fill_arm(self._arm_model, qv, _as_q(q))
        return qv

    # ----------------------------------------------------------------- numeric kinematics
    def arm_fk(self, q: Sequence[float], frame: str = EE_FRAME) -> tuple[np.ndarray, np.ndarray]:
        """Pose ``(p, R)`` of ``frame`` in ``j2n6s300_link_base`` (m, rotation matrix)."""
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

    def link_poses(self, base_pose: Sequence[float], q: Sequence[float]) -> dict[str, np.ndarray]:
        """World pose (4x4) of every link frame, by name (for the twin checks and the viewer)."""
        pin.framesForwardKinematics(self.model, self.data, self.configuration(base_pose, q))
        return {
            f.name: self.data.oMf[i].homogeneous.copy()
            for i, f in enumerate(self.model.frames)
            if f.type == pin.FrameType.BODY
        }

    def arm_jacobian(self, q: Sequence[float], frame: str = EE_FRAME) -> np.ndarray:
        """6x6 geometric Jacobian of ``frame`` w.r.t. the arm joints, in ``j2n6s300_link_base``.

        Rows: linear velocity (m/s) then angular velocity (rad/s) of the frame origin, expressed in
        the arm base frame; columns: joints 1..6.
        """
        m, d = self._arm_model, self._arm_data
        qv = self._arm_configuration(q)
        pin.computeJointJacobians(m, d, qv)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, m.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        cols = [m.joints[m.getJointId(n)].idx_v for n in kin.ARM_JOINTS]
        R = self._T_base_armbase[:3, :3].T
        J = J[:, cols]
        return np.vstack([R @ J[:3], R @ J[3:]])

    def manipulability(self, q: Sequence[float], frame: str = EE_FRAME) -> float:
        """det(J J^T) of the 6x6 arm Jacobian (the seed's singularity measure, eq. 7e)."""
        J = self.arm_jacobian(q, frame)
        return float(np.linalg.det(J @ J.T))

    def whole_body_jacobian(
        self, base_pose: Sequence[float], q: Sequence[float], frame: str = TRAY_FRAME
    ) -> np.ndarray:
        """6x8 world-aligned Jacobian of ``frame`` w.r.t. ``(v, omega, dq1..dq6)``.

        Rows: linear (m/s) then angular (rad/s) velocity of the frame origin in world axes. The base
        columns respect the nonholonomic constraint: no sideways velocity.
        """
        m, d = self.model, self.data
        qv = self.configuration(base_pose, q)
        pin.computeJointJacobians(m, d, qv)
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, m.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        root_v = m.joints[self._root_id].idx_v  # planar: (vx_local, vy_local, omega)
        cols = [root_v, root_v + 2] + [m.joints[m.getJointId(n)].idx_v for n in kin.ARM_JOINTS]
        return J[:, cols]

    # ----------------------------------------------------------------- symbolic kinematics
    def casadi_arm_fk(self, frame: str = EE_FRAME) -> ca.Function:
        """CasADi function ``q (6) -> (p (3), R (3x3))`` of ``frame`` in ``j2n6s300_link_base``."""
        q = ca.SX.sym("q", 6)
        joints = chain(self.urdf, ARM_BASE_FRAME, frame)
        T = chain_fk_casadi(joints, dict(zip(kin.ARM_JOINTS, ca.vertsplit(q), strict=True)))
        return ca.Function(f"arm_fk_{frame}", [q], [T[:3, 3], T[:3, :3]], ["q"], ["p", "R"])

    def casadi_world_fk(self, frame: str = TRAY_FRAME) -> ca.Function:
        """CasADi function ``(base (3), q (6)) -> (p (3), R (3x3))`` of ``frame`` in the world."""
        base = ca.SX.sym("base", 3)
        q = ca.SX.sym("q", 6)
        c, s = ca.cos(base[2]), ca.sin(base[2])
        R_wb = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        T_wb = homogeneous(R_wb, ca.vertcat(base[0], base[1], 0))
        joints = chain(self.urdf, BASE_LINK, frame)
        T = T_wb @ chain_fk_casadi(joints, dict(zip(kin.ARM_JOINTS, ca.vertsplit(q), strict=True)))
        return ca.Function(
            f"world_fk_{frame}", [base, q], [T[:3, 3], T[:3, :3]], ["base", "q"], ["p", "R"]
        )

    def casadi_manipulability(self, frame: str = EE_FRAME) -> ca.Function:
        """CasADi function ``q -> det(J J^T)`` with J the 6x6 geometric Jacobian in the arm base."""
        q = ca.SX.sym("q", 6)
        p, R = self.casadi_arm_fk(frame)(q)
        Jv = ca.jacobian(p, q)
        # Angular part: omega^ = dR/dt R^T, so column i of J_w is vee(dR/dq_i R^T).
        cols = []
        for i in range(6):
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
    """Forward kinematics of the j2n6s300: ``j2n6s300_end_effector`` in ``j2n6s300_link_base``.

    Args:
        q: six joint angles, rad, Kinova's physical convention.

    Returns:
        ``(p, R)``: position (3,) in m and rotation matrix (3, 3).
    """
    return default_model().arm_fk(q, EE_FRAME)


def manipulability(q: Sequence[float] | np.ndarray) -> float:
    """det(J J^T) of the arm's end-effector Jacobian at ``q`` (seed eq. 7e)."""
    return default_model().manipulability(q, EE_FRAME)


def integrate_unicycle(pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact pose after ``dt`` s at constant forward speed ``v`` and yaw rate ``omega``.

    Args:
        pose: ``(x, y, yaw)`` of ``base_link`` in the world, m, m, rad.
        v: forward speed, m/s.
        omega: yaw rate, rad/s.
        dt: duration, s.

    Returns:
        The new pose ``(x, y, yaw)`` (the robot moves along a circular arc, or straight).
    """
    x, y, yaw = (float(c) for c in pose)
    dyaw = omega * dt
    if abs(dyaw) < 1e-9:  # straight (second-order term of the arc kept)
        mid = yaw + 0.5 * dyaw
        return np.array([x + v * dt * math.cos(mid), y + v * dt * math.sin(mid), yaw + dyaw])
    r = v / omega
    return np.array([
        x + r * (math.sin(yaw + dyaw) - math.sin(yaw)),
        y - r * (math.cos(yaw + dyaw) - math.cos(yaw)),
        yaw + dyaw,
    ])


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
