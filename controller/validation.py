"""Checks of numeric inputs shared by the controllers and the twin."""

from __future__ import annotations

from typing import Any

import numpy as np


def finite_vector(value: Any, size: int, name: str) -> np.ndarray:
    """``value`` as a float vector of ``size`` finite numbers.

    Raises:
        ValueError: wrong size (``"name: expected 3 numbers, got 2"``) or a NaN/inf
            (``"name: values must be finite"``); a value that is not numeric at all raises
            :class:`TypeError` or :class:`ValueError` from NumPy.
    """
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected {size} numbers, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite")
    return arr
