"""The twin's plain-float helpers (sims.bullet) give the same bits as the NumPy they replace."""

from __future__ import annotations

import numpy as np
import pybullet

from sloshless.sims import bullet


def _random_rotations(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for q in rng.normal(size=(n, 4)):
        q = q / np.linalg.norm(q)
        out.append(np.array(pybullet.getMatrixFromQuaternion(q.tolist())).reshape(3, 3))
    return out


def test_rotate_t_is_r_transpose_times_v_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    for R in _random_rotations(500):
        v = rng.normal(size=3) * rng.uniform(0.0, 5.0)
        got = bullet.rotate_t(tuple(R.ravel().tolist()), *v.tolist())
        np.testing.assert_array_equal(np.array(got), R.T @ v)


def test_rows_and_rotation_round_trip() -> None:
    quat_xyzw = [0.1, -0.3, 0.2, 0.9]
    rows = bullet.rows_from_quat_xyzw(quat_xyzw)
    np.testing.assert_array_equal(bullet.rotation_of_rows(rows),
                                  bullet.rotation_from_quat_xyzw(quat_xyzw))


def test_norm3_is_numpy_norm_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    for v in rng.normal(size=(2000, 3)) * rng.uniform(0.0, 10.0, size=(2000, 1)):
        assert bullet.norm3(*v.tolist()) == np.linalg.norm(v)


def test_frame_velocity_adds_omega_cross_the_com_to_frame_offset() -> None:
    """getLinkState's linear velocity is the centre of mass's; the frame's is
    v_com + omega x (p_frame - p_com)."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        p_com, p_frame, v_com, omega = rng.normal(size=(4, 3))
        state = (tuple(p_com), None, None, None, tuple(p_frame), None, tuple(v_com),
                 tuple(omega))
        expected = v_com + bullet.cross3(omega, p_frame - p_com)
        np.testing.assert_array_equal(np.array(bullet.frame_velocity(state)), expected)
    # a link turning about its centre of mass: its frame 1 m out along x moves along +y
    state = ((0, 0, 0), None, None, None, (1.0, 0, 0), None, (0, 0, 0), (0, 0, 2.0))
    assert bullet.frame_velocity(state) == (0.0, 2.0, 0.0)
