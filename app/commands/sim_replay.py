"""``sloshless sim replay TRAJ.json``: play a trajectory file on the pybullet twin
(:mod:`sims.trajectory_replay`) and report per object the peak slip, tilt, whether it fell and
whether its water spilled.

Reads what check-trajectory and retime read (a MoveIt ``JointTrajectory``, optionally the base
joints, a ``cup`` or a ``payload``). Exit status: 0 nothing spilled, fell or slid more than
``--max-slip-mm``; 1 something did; 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sloshless.app.commands._args import add_robot_option, error, finite_number, robot_model


def register(sim_sub: argparse._SubParsersAction) -> None:
    """Add ``replay`` to ``sloshless sim``'s subcommands."""
    p = sim_sub.add_parser(
        "replay", help="play a trajectory file (MoveIt JointTrajectory JSON) on the twin: "
        "spill, slip, fell per object",
        description="Play TRAJ.json (the check-trajectory / retime format) on the pybullet "
        "twin, tracked with feedback at the control rate, then hold still for the file's "
        "settle time; print per object the peak slip (mm), tilt, fell and spill. "
        "Exit 0: no spill, nothing fell, no slip over --max-slip-mm; 1: otherwise; "
        "2: bad input.",
    )
    p.add_argument("file", metavar="TRAJ.json", help="trajectory file ('-' reads stdin)")
    p.add_argument("--payload", metavar="NAME_OR_FILE",
                   help="replay with this payload instead of the file's: cup, a shipped "
                   "scenario's name (waiter, seven, ...) or a YAML file with a payload: list")
    p.add_argument("--max-slip-mm", default="5", metavar="MM",
                   help="slip above which an object fails, mm (default 5)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    add_robot_option(p)
    p.set_defaults(func=run)


def _read(source: str) -> str:
    if source == "-":
        return sys.stdin.read()
    try:
        return Path(source).read_text()
    except UnicodeDecodeError:
        raise ValueError(f"{source}: not a text (JSON) file") from None
    except OSError as exc:
        raise ValueError(f"{source}: cannot read: {exc.strerror or exc}") from None


def run(args: argparse.Namespace) -> int:
    from sloshless.controller.trajectory_check import decode_json, parse_request
    from sloshless.sims.trajectory_replay import replay_trajectory

    source = "stdin" if args.file == "-" else args.file
    try:
        slip = finite_number(args.max_slip_mm, "--max-slip-mm")
        if slip is None or slip <= 0:
            raise ValueError(f"--max-slip-mm must be positive, got {args.max_slip_mm!r}")
        robot = robot_model(args.robot, "sim replay")
        request = parse_request(decode_json(_read(args.file), source), source=source,
                                arm=robot.joint_names)
        payload = None
        if args.payload:
            from sloshless.app.commands.bench.mpc import bench_payload

            payload = bench_payload(args.payload)
        report = replay_trajectory(request, robot=robot, payload=payload,
                                   max_slip_m=1e-3 * slip)
    except ValueError as exc:
        return error("sim replay", str(exc))
    if args.json:
        print(report.model_dump_json())
    else:
        print(f"{source}: {report.duration_s:.3f} s on the twin: "
              f"{'passes' if report.passes else 'FAILS'}"
              + (f" (spilled at {report.first_spill_t:.2f} s)" if report.spilled else ""))
        for o in report.objects:
            water = (f", {'SPILLED' if o.spilled else 'no spill'} (margin "
                     f"{o.min_spill_margin:.3f})" if o.liquid else "")
            print(f"  {o.name}: slip {o.max_slip_mm:.2f} mm, tilt {o.max_tilt_deg:.2f} deg"
                  f"{', FELL' if o.fell else ''}{water}")
    return 0 if report.passes else 1
