"""Angles: the one wrap used everywhere (rad)."""

from __future__ import annotations

import math


def wrap_angle(a: float) -> float:
    """``a`` (rad) wrapped to (-pi, pi]: the equivalent angle nearest zero, +pi for a half turn."""
    return math.atan2(math.sin(a), math.cos(a))
