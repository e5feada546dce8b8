"""Angles: the one wrap used everywhere, a frame's heading and its tilt from level (rad), and
the rotation about z."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped to (-pi, pi]: the equivalent angle nearest zero, +pi for a half turn."""
    return math.atan2(math.sin(a), math.cos(a))


def yaw_of(R: Any) -> float:
    """Heading of a rotation's x axis about z (rad): ``R`` a 3x3 rotation matrix (array-like)."""
    return math.atan2(float(R[1][0]), float(R[0][0]))


def tilt_of(R: Any) -> float:
    """Angle between a rotation's z axis and world z (rad, in [0, pi]): ``R`` a 3x3 rotation
    matrix (array-like) of a frame in the world, e.g. the tray's tilt from level."""
    return tilt_of_cos(float(R[2][2]))


def tilt_of_cos(cos_tilt: float) -> float:
    """:func:`tilt_of` from ``R[2, 2]`` (the z component of the frame's z axis) alone, rad; a
    value rounded past +-1 counts as +-1."""
    return math.acos(max(-1.0, min(1.0, cos_tilt)))


def tilt_deg_of(R: Any) -> float:
    """:func:`tilt_of` in degrees."""
    return math.degrees(tilt_of(R))


def tilts_of(R: Any) -> np.ndarray:
    """:func:`tilt_of` of a stack of rotations ``R`` (..., 3, 3), rad, shape (...)."""
    return np.arccos(np.clip(np.asarray(R)[..., 2, 2], -1.0, 1.0))


def rot_z(yaw: float) -> np.ndarray:
    """Rotation matrix (3x3) by ``yaw`` rad about z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angles(a: Any) -> np.ndarray:
    """``a`` (rad, array-like) wrapped elementwise to (-pi, pi]: :func:`wrap_angle` for arrays."""
    return np.arctan2(np.sin(a), np.cos(a))
