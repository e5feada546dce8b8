"""Checks of inputs shared by the controllers, the twin and the service: numeric vectors, and
the strict pydantic bases every config, scenario and file model derives from."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError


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


def error_message(err: Mapping[str, Any], *, unknown_field: bool = False) -> str:
    """One pydantic error's message, without pydantic's ``"Value error, "`` prefix;
    ``"unknown field"`` for a field the model does not have where ``unknown_field``."""
    if unknown_field and err["type"] == "extra_forbidden":
        return "unknown field"
    return str(err["msg"]).removeprefix("Value error, ")


def error_path(loc: Sequence[int | str], *, indices: bool = True) -> str:
    """A pydantic error location as a dotted field path (``objects.0.radius``); list indices
    left out where not ``indices`` (``objects.radius``); empty for the model itself. A key of
    the input that is no plain name (an unknown field ``"a\nb"``) is quoted
    (:func:`shown_name`)."""
    return ".".join(shown_name(p) if isinstance(p, str) else str(p)
                    for p in loc if indices or not isinstance(p, int))


def error_line(err: Mapping[str, Any], *, indices: bool = True, top: str = "",
               unknown_field: bool = False) -> str:
    """One pydantic error as the project's one line, ``field.path: message``: the path as
    :func:`error_path`, ``top`` in its place for an error of the model itself (``""``: the
    message alone), the message as :func:`error_message`."""
    where = error_path(err["loc"], indices=indices) or top
    msg = error_message(err, unknown_field=unknown_field)
    return f"{where}: {msg}" if where else msg


def shown_name(name: str, limit: int = 40) -> str:
    """A name taken from the input, as an error line shows it: as written when it is a plain
    printable name of at most ``limit`` characters, else quoted (``repr``, cut to ``limit``
    characters), so that no input can break the line."""
    if name and len(name) <= limit and name.isprintable() and name.strip() == name:
        return name
    return repr(name[:limit]) + ("..." if len(name) > limit else "")


def more_errors(exc: ValidationError) -> str:
    """``" (and N more)"`` after the first of ``exc``'s errors (``""`` for one error)."""
    n = exc.error_count()
    return f" (and {n - 1} more)" if n > 1 else ""


def format_validation_error(exc: ValidationError, *, indices: bool = True, top: str = "",
                            unknown_field: bool = False, more: bool = True) -> str:
    """The first error of ``exc`` as one line, ``field.path: message`` (:func:`error_line`),
    and how many more there are where ``more``."""
    line = error_line(exc.errors(include_url=False)[0], indices=indices, top=top,
                      unknown_field=unknown_field)
    return line + more_errors(exc) if more else line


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
