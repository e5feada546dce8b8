"""Checks of inputs shared by the controllers, the twin and the service: numeric vectors, and
the strict pydantic bases every config, scenario and file model derives from."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A pydantic model that refuses unknown fields (``extra="forbid"``)."""

    model_config = ConfigDict(extra="forbid")


class FrozenModel(StrictModel):
    """A :class:`StrictModel` whose instances are immutable (``frozen``)."""

    model_config = ConfigDict(frozen=True)


class FiniteFrozenModel(FrozenModel):
    """A :class:`FrozenModel` that refuses inf and NaN (``allow_inf_nan=False``): configs and
    scenario files."""

    model_config = ConfigDict(allow_inf_nan=False)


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
