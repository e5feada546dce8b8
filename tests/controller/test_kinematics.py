"""Arm and whole-robot kinematics against Kinova's description, the seed's DH table, pinocchio."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller import kinova_j2n6s300 as kin
from sloshless.controller.kinematics import (
    EE_FRAME,
    TRAY_FRAME,
    arm_fk,
    default_model,
    manipulability,
)

RNG_SEED = 20261213


def random_q(n: int, seed: int = RNG_SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 2 * np.pi, (n, 6))
    q[:, 1] = rng.uniform(np.radians(47), np.radians(313), n)
    q[:, 2] = rng.uniform(np.radians(19), np.radians(341), n)
    return q


# The seed report's DH table (fig. 4), Kinova's classic j2n6s300 parameters.
D1, D2, D3, D4, D5, D6, E2 = 0.2755, 0.4100, 0.2073, 0.0741, 0.0741, 0.1600, 0.0098
AA = np.pi / 6  # half the 60 deg wrist curvature
SA, S2A = np.sin(AA), np.sin(2 * AA)
D4B = D3 + SA / S2A * D4
D5B = SA / S2A * D4 + SA / S2A * D5
D6B = SA / S2A * D5 + D6
DH = [(np.pi / 2, 0, D1), (np.pi, D2, 0), (np.pi / 2, 0, -E2),
      (2 * AA, 0, -D4B), (2 * AA, 0, -D5B), (np.pi, 0, -D6B)]  # (alpha, a, d)


def dh_fk(q: np.ndarray) -> np.ndarray:
    """Standard DH forward kinematics with the physical-to-DH angle map."""
    theta = [-q[0], q[1] - np.pi / 2, q[2] + np.pi / 2, q[3], q[4] - np.pi, q[5] + np.pi / 2]
    T = np.eye(4)
    for (alpha, a, d), th in zip(DH, theta, strict=True):
        ca_, sa_, ct, st = np.cos(alpha), np.sin(alpha), np.cos(th), np.sin(th)
        T = T @ np.array([[ct, -st * ca_, st * sa_, a * ct], [st, ct * ca_, -ct * sa_, a * st],
                          [0, sa_, ca_, d], [0, 0, 0, 1]])
    return T


def test_home_posture_matches_kinova() -> None:
    p, R = arm_fk(kin.HOME_Q)
    assert np.allclose(p, [0.2127, -0.2566, 0.5070], atol=1e-3)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("q", random_q(25))
def test_dh_table_reproduces_fk(q: np.ndarray) -> None:
    p, R = arm_fk(q)
    T = dh_fk(q)
    assert np.abs(p - T[:3, 3]).max() < 1e-4  # 0.1 mm
    # The DH end frame is the URDF's j2n6s300_end_effector.
    assert np.allclose(T[:3, :3].T @ R, np.eye(3), atol=1e-6)


def test_casadi_fk_equals_pinocchio() -> None:
    model = default_model()
    for frame in (EE_FRAME, TRAY_FRAME):
        fk = model.casadi_arm_fk(frame)
        for q in random_q(50, seed=1):
            p_ca, R_ca = fk(q)
            p, R = model.arm_fk(q, frame)
            assert np.abs(np.asarray(p_ca).ravel() - p).max() < 1e-9
            assert np.abs(np.asarray(R_ca) - R).max() < 1e-9


def test_casadi_world_fk_equals_pinocchio() -> None:
    model = default_model()
    fk = model.casadi_world_fk(TRAY_FRAME)
    rng = np.random.default_rng(2)
    for q in random_q(30, seed=3):
        base = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        p_ca, R_ca = fk(base, q)
        p, R = model.frame_pose(base, q, TRAY_FRAME)
        assert np.abs(np.asarray(p_ca).ravel() - p).max() < 1e-9
        assert np.abs(np.asarray(R_ca) - R).max() < 1e-9


def test_jacobian_matches_finite_differences() -> None:
    model = default_model()
    q = random_q(1, seed=4)[0]
    J = model.arm_jacobian(q, EE_FRAME)
    eps = 1e-6
    p0, R0 = model.arm_fk(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        p1, R1 = model.arm_fk(q + dq)
        assert np.allclose((p1 - p0) / eps, J[:3, i], atol=1e-5)
        W = (R1 - R0) / eps @ R0.T
        assert np.allclose([W[2, 1], W[0, 2], W[1, 0]], J[3:, i], atol=1e-5)


def test_whole_body_jacobian_is_nonholonomic() -> None:
    model = default_model()
    q, base = np.array(kin.HOME_Q), np.array([1.0, -0.5, 0.7])
    J = model.whole_body_jacobian(base, q)
    eps, dt = 1e-6, 1.0
    v, omega = 0.3, 0.2
    # Integrate the unicycle for a tiny step and compare with J @ (v, omega, 0...).
    b1 = base + eps * dt * np.array([v * np.cos(base[2]), v * np.sin(base[2]), omega])
    p0, _ = model.frame_pose(base, q)
    p1, _ = model.frame_pose(b1, q)
    assert np.allclose((p1 - p0) / eps, J[:3, :2] @ [v, omega], atol=1e-5)


def test_manipulability_casadi_equals_pinocchio_and_vanishes_at_singularity() -> None:
    model = default_model()
    w = model.casadi_manipulability()
    for q in random_q(10, seed=5):
        assert float(w(q)) == pytest.approx(model.manipulability(q), rel=1e-7, abs=1e-12)
    assert manipulability(kin.HOME_Q) > 1e-5
    # Elbow fully stretched (joint 3 at 180 deg: upper arm and forearm aligned) is singular.
    q = np.array(kin.HOME_Q)
    q[2] = np.pi
    q[4] = np.pi
    assert model.manipulability(q) < 1e-3 * manipulability(kin.HOME_Q)


def test_tray_is_level_at_home() -> None:
    p, R = default_model().frame_pose([0, 0, 0], kin.HOME_Q, TRAY_FRAME)
    tilt = np.degrees(np.arccos(np.clip(R[2, 2], -1, 1)))
    assert tilt < 0.01
    assert p[2] > 0.5


def test_bad_joint_vectors_are_rejected() -> None:
    with pytest.raises(ValueError, match="6 arm joint angles"):
        arm_fk([0.0] * 5)
    with pytest.raises(ValueError, match="finite"):
        arm_fk([0, 0, 0, 0, 0, float("nan")])
