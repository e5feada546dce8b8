"""The cost's SO(3) orientation error (seed eq. 6) and the stage parameters."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from controller.nmpc.config import NmpcConfig
from controller.nmpc.costs import (
    NP,
    P_W_POS,
    P_W_TILT,
    horizon_params,
    orientation_error,
    stage_params,
)


def _rz(yaw):
    return Rotation.from_euler("z", yaw).as_matrix()


def test_orientation_error_zero_at_goal():
    R = _rz(0.7)
    assert np.allclose(orientation_error(R, R, lib=np), 0.0)


def test_orientation_error_positive_elsewhere_and_equals_trace_form():
    rng = np.random.default_rng(0)
    R_ref = _rz(-1.2)
    for _ in range(50):
        R = Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0.01, 3.0)).as_matrix() @ R_ref
        E = orientation_error(R, R_ref, lib=np)
        assert E.shape == (9,)
        assert E @ E > 0
        assert np.isclose(E @ E, 2 * (3 - np.trace(R.T @ R_ref)))


def test_tilt_column_sees_only_the_tilt():
    """The third column of I - R^T R_ref ignores the heading and grows with the tilt."""
    R_ref = _rz(0.3)
    yawed = _rz(1.3)
    assert np.allclose(orientation_error(yawed, R_ref, lib=np)[6:9], 0.0)
    tilted = Rotation.from_euler("y", 0.2).as_matrix() @ R_ref
    assert np.linalg.norm(orientation_error(tilted, R_ref, lib=np)[6:9]) > 0.1


def test_horizon_params_equal_stage_params():
    cfg = NmpcConfig()
    n = 6
    rng = np.random.default_rng(1)
    p = rng.normal(size=(n, 3))
    yaw = rng.normal(size=n)
    base = rng.normal(size=(n, 3))
    phase = np.linspace(0, 1, n)
    q = rng.normal(size=6)
    P = horizon_params(cfg, p, yaw, base, q, phase, 0.4)
    assert P.shape == (NP, n)
    for k in range(n):
        ref = stage_params(cfg, p[k], yaw[k], base[k], q, phase[k], terminal=k == n - 1,
                           friction_scale=0.4)
        assert np.allclose(P[:, k], ref)
    # transport weights light on the tilt, goal weights heavy
    assert P[P_W_TILT, 0] < P[P_W_TILT, n - 2]
    assert P[P_W_POS, 0] < P[P_W_POS, n - 2]
