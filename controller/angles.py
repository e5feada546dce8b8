"""Angles: the one wrap used everywhere, a frame's heading and its tilt from level (rad)."""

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
    return math.acos(max(-1.0, min(1.0, float(R[2][2]))))


def wrap_angles(a: Any) -> np.ndarray:
    """``a`` (rad, array-like) wrapped elementwise to (-pi, pi]: :func:`wrap_angle` for arrays."""
    return np.arctan2(np.sin(a), np.cos(a))
