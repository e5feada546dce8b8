"""Argument helpers shared by the ``sloshless`` subcommands."""

from __future__ import annotations

import math
import sys


def finite_number(text: str | None, flag: str) -> float | None:
    """``text`` as a finite float (``None`` stays ``None``).

    Raises:
        ValueError: not a number, or not finite; the message names ``flag``.
    """
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{flag} must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{flag} must be a finite number, got {text!r}")
    return value


def error(command: str, msg: str) -> int:
    """Print ``sloshless COMMAND: error: MSG`` on stderr; returns the exit code of a usage or
    input error (2), for ``return error(...)``."""
    print(f"sloshless {command}: error: {msg}", file=sys.stderr)
    return 2
