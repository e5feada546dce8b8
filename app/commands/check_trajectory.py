"""``sloshless check-trajectory FILE.json``: does this base + arm trajectory spill the water?

Replays a MoveIt-style ``JointTrajectory`` (format: :mod:`controller.trajectory_schema`) through the
kinematics, the slosh model and the cup's contact conditions and prints the verdict as one JSON
object. Exit status: 0 no violation, 1 some violation (re-plan), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys

from pydantic import ValidationError

from sloshless.app.commands._args import add_robot_option, finite_number, robot_model
from sloshless.controller.trajectory_check import (
    check_trajectory,
    decode_json,
    load_trajectory,
    parse_request,
)
from sloshless.controller.trajectory_schema import CheckOptions
from sloshless.controller.validation import format_validation_error

#: option -> CheckOptions field
_OPTIONS = {"--rate": "sample_rate_hz", "--settle": "settle_s", "--mu-margin": "mu_margin"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check-trajectory",
        help="replay a joint trajectory (MoveIt JointTrajectory JSON) and report spills",
        description="Replay a time-stamped base + arm joint trajectory through the kinematics, "
        "the water model and the cup's no-slip/no-tip conditions; print a verdict JSON. "
        "Exit 0: no violation, 1: violations, 2: bad input.",
    )
    p.add_argument("file", metavar="FILE.json", help="trajectory file ('-' reads stdin)")
    p.add_argument("--rate", default=None, metavar="HZ",
                   help="replay sample rate, Hz (default: the file's, else 500)")
    p.add_argument("--settle", default=None, metavar="S",
                   help="water simulated after the last point, s (default 2)")
    p.add_argument("--mu-margin", default=None, metavar="F",
                   help="fraction of the friction coefficient held back (default 0)")
    p.add_argument("--pretty", action="store_true", help="indent the JSON")
    add_robot_option(p)
    p.set_defaults(func=run)


def _overrides(args: argparse.Namespace) -> dict[str, float]:
    out = {}
    for flag, field in _OPTIONS.items():
        value = finite_number(getattr(args, field_attr(flag)), flag)
        if value is not None:
            out[field] = value
    return out


def field_attr(flag: str) -> str:
    """argparse attribute of an option (``--mu-margin`` -> ``mu_margin``)."""
    return flag.lstrip("-").replace("-", "_")


def run(args: argparse.Namespace) -> int:
    robot = robot_model(args.robot, "check-trajectory")
    if args.file == "-":
        request = parse_request(decode_json(sys.stdin.read(), "stdin"), source="stdin",
                                arm=robot.joint_names)
    else:
        request = load_trajectory(args.file, arm=robot.joint_names)
    overrides = _overrides(args)
    options = request.options
    if overrides:
        try:
            options = CheckOptions.model_validate({**options.model_dump(), **overrides})
        except ValidationError as exc:
            field = str(exc.errors()[0]["loc"][0])
            flag = next(f for f, name in _OPTIONS.items() if name == field)
            raise ValueError(f"{flag}: {format_validation_error(exc)}") from None
    try:
        result = check_trajectory(request, robot=robot, options=options)
    except ValueError as exc:  # the file validated but cannot be replayed: name it
        raise ValueError(f"{'stdin' if args.file == '-' else args.file}: {exc}") from None
    print(result.model_dump_json(indent=2 if args.pretty else None))
    return 1 if result.spills else 0
