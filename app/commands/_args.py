"""Argument helpers shared by the ``sloshless`` subcommands."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path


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


#: The environment variable naming the robot description file (as ``--robot FILE``).
ROBOT_ENV = "SLOSHLESS_ROBOT"


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--robot FILE`` to a subcommand's parser (read with :func:`robot_file`)."""
    parser.add_argument("--robot", metavar="FILE", default=None,
                        help=f"robot description file (default: ${ROBOT_ENV}, else "
                        "controller/data/robots/jackal-j2n6s300.yaml)")


def robot_file(value: str | None) -> Path:
    """The robot description file a command runs with: ``value`` (``--robot FILE``) where
    given, else ``$SLOSHLESS_ROBOT`` where set and not empty, else the default robot's file.

    Raises:
        ValueError: the file named does not exist (the message names where it came from).
    """
    from sloshless.controller.robot_description import DEFAULT_ROBOT_FILE

    if value is not None:
        origin = "--robot"
    elif os.environ.get(ROBOT_ENV, "").strip():
        value, origin = os.environ[ROBOT_ENV].strip(), ROBOT_ENV
    else:
        return DEFAULT_ROBOT_FILE
    path = Path(value).expanduser()
    if not path.is_file():
        raise ValueError(f"{origin}: no robot description file at {value!r}")
    return path


def robot_model(value: str | None, command: str):
    """The :class:`~controller.kinematics.RobotModel` a command runs with (:func:`robot_file`:
    ``--robot FILE``, ``$SLOSHLESS_ROBOT`` or the default robot, whose cached model it is); the
    file's warnings (meshes not found) printed as ``sloshless COMMAND: warning: ...``.

    Raises:
        ValueError: no such file, or a bad one (one line naming the file and the field).
    """
    import warnings

    from sloshless.controller.kinematics import RobotModel, default_model
    from sloshless.controller.robot_description import (
        DEFAULT_ROBOT_FILE,
        RobotFileWarning,
        load_robot_description,
    )

    path = robot_file(value)
    if path == DEFAULT_ROBOT_FILE:
        return default_model()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RobotFileWarning)
        description = load_robot_description(path)
    for w in caught:
        print(f"sloshless {command}: warning: {w.message}", file=sys.stderr)
    return RobotModel(description)
