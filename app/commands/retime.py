"""``sloshless retime IN.json``: the same path, retimed as fast as the robot and every contact
allow with the water kept in (:mod:`controller.retime`).

Reads what check-trajectory reads (a MoveIt ``JointTrajectory``, optionally the base joints, a
``cup`` or a ``payload``); writes the retimed file in the same format (``--out``; without it and
without ``--json``, on stdout): the same joint names, positions on the same path through the same
waypoints, with velocities and accelerations at every point, and the file's cup or payload and
options, so that ``sloshless check-trajectory OUT.json`` judges exactly what was retimed.
``--json`` prints ``{"duration_s", "original_duration_s", "uniform_scaling_duration_s",
"optimal_duration_s", "solve_ms", "passes", "objects", ...}``. Never slower than the uniform
scaling: where the original timing uniformly slowed down is faster than TOPP-RA's (or that does
not pass), that is what is written (``"method": "uniform scaling"``; with ``--no-uniform`` there
is none to compare). Exit status: 0 the retimed
trajectory passes, 1 it does not (the path's own fault: see ``violations``), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from sloshless.app.commands._args import add_robot_option, robot_model
from sloshless.controller.trajectory_check import decode_json, parse_request

#: ``time_from_start`` written as the input wrote its first point's: seconds, ROS 1 or ROS 2.
_TIME_STYLES = ("float", "ros1", "ros2")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "retime",
        help="retime a joint trajectory (MoveIt JointTrajectory JSON) on the same path so that "
        "it does not spill, as fast as allowed",
        description="Retime a base + arm trajectory on the same path: TOPP-RA (toppra) on the "
        "quasi-static contact and water constraints of every object and the robot's limits, "
        "a linear water surrogate and then check-trajectory's verdict (the water's pendulum), "
        "with local tightening where they find a spill, iterated. Prints or writes the "
        "retimed file; --json prints the report. "
        "Exit 0: the retimed trajectory passes, 1: it does not, 2: bad input.",
    )
    p.add_argument("file", metavar="IN.json", help="trajectory file ('-' reads stdin)")
    p.add_argument("--out", metavar="OUT.json", help="write the retimed file here")
    p.add_argument("--payload", metavar="NAME_OR_FILE",
                   help="retime for this payload instead of the file's: cup (the default cup), "
                   "a shipped scenario's name (waiter, seven, ...) or a YAML file with a "
                   "payload: list")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--optimal", action="store_true",
                   help="also compute optimal_duration_s: the least duration along the same path "
                   "with the pendulum (IPOPT on a direct transcription, 60 intervals, from the "
                   "retimed timing; seconds; null when IPOPT does not converge)")
    p.add_argument("--no-uniform", action="store_true",
                   help="skip the uniform-scaling bisection (uniform_scaling_duration_s null)")
    p.add_argument("--pretty", action="store_true", help="indent the JSON")
    add_robot_option(p)
    p.set_defaults(func=run)


def _time_style(raw: Any) -> str:
    jt = raw.get("joint_trajectory", raw) if isinstance(raw, dict) else {}
    try:
        t = jt["points"][0]["time_from_start"]
    except (KeyError, IndexError, TypeError):
        return "float"
    if isinstance(t, dict):
        return "ros1" if ("secs" in t or "nsecs" in t) else "ros2"
    return "float"


def _stamp(t: float, style: str) -> float | dict[str, int]:
    if style == "float":
        return round(t, 9)
    whole = int(t)
    frac = int(round((t - whole) * 1e9))
    if frac >= 1_000_000_000:
        whole, frac = whole + 1, frac - 1_000_000_000
    return {"secs": whole, "nsecs": frac} if style == "ros1" else {"sec": whole, "nanosec": frac}


def retimed_file(raw: Any, result, payload_given: bool) -> dict[str, Any]:
    """The retimed trajectory as a file in the input's layout (flat or wrapped in
    ``joint_trajectory``, its time style, its cup, payload and options)."""
    style = _time_style(raw)
    jt = result.request.joint_trajectory
    traj = {"joint_names": list(jt.joint_names),
            "points": [{"positions": p.positions, "velocities": p.velocities,
                        "accelerations": p.accelerations,
                        "time_from_start": _stamp(p.t, style)} for p in jt.points]}
    raw = raw if isinstance(raw, dict) else {}
    wrapped = "joint_trajectory" in raw
    out: dict[str, Any] = {"joint_trajectory": traj} if wrapped else dict(traj)
    inner = raw.get("joint_trajectory") if wrapped else None
    if isinstance(inner, dict) and "header" in inner:
        out["joint_trajectory"]["header"] = inner["header"]
    if payload_given or "payload" in raw:
        out["payload"] = [o.model_dump(exclude_none=True)
                          for o in result.request.payload.objects]
    elif "cup" in raw:
        out["cup"] = raw["cup"]
    if "options" in raw:
        out["options"] = raw["options"]
    return out


def report(result, uniform_s: float | None, optimal_s: float | None) -> dict[str, Any]:
    """The ``--json`` report."""
    v = result.verdict
    return {
        "duration_s": result.duration_s,
        "original_duration_s": result.original_duration_s,
        "uniform_scaling_duration_s": uniform_s,
        "optimal_duration_s": optimal_s,
        "solve_ms": result.solve_ms,
        "solve_cpu_ms": result.solve_cpu_ms,
        "check_ms": result.check_ms,
        "method": result.method,
        "retimed_duration_s": result.retimed_duration_s,
        "iterations": result.iterations,
        "points": len(result.request.joint_trajectory.points),
        "passes": result.passes,
        "original_passes": not result.original.spills,
        "min_spill_margin": v.min_spill_margin,
        "max_slosh_deg": v.max_slosh_deg,
        "violations": [x.model_dump() for x in v.violations],
        "objects": [o.model_dump() for o in v.objects],
    }


def run(args: argparse.Namespace) -> int:
    from sloshless.controller.retime import prefer_uniform, retime, uniform_scaling

    robot = robot_model(args.robot, "retime")

    source = "stdin" if args.file == "-" else args.file
    if args.file == "-":
        text = sys.stdin.read()
    else:
        try:
            text = Path(args.file).read_text()
        except UnicodeDecodeError:
            raise ValueError(f"{source}: not a text (JSON) file") from None
        except OSError as exc:
            raise ValueError(f"{source}: cannot read: {exc.strerror or exc}") from None
    raw = decode_json(text, source)
    request = parse_request(raw, source=source, arm=robot.joint_names)
    payload = None
    if args.payload:
        from sloshless.app.commands.bench.mpc import bench_payload

        payload = bench_payload(args.payload)
    try:
        result = retime(request, robot=robot, payload=payload)
        uniform = None
        if not args.no_uniform:
            factor = uniform_scaling(request, robot, payload=payload, original=result.original)
            uniform = None if factor is None else factor * result.original_duration_s
        optimal = None
        if args.optimal:
            from sloshless.controller.retime.optimal import optimal_duration

            opt = optimal_duration(request, result, robot=robot)
            optimal = opt.duration_s if opt.success else None
        if not args.no_uniform:  # never slower than the uniform scaling
            result = prefer_uniform(result, request, factor, robot, payload=payload)
    except ValueError as exc:  # validated but cannot be replayed or retimed: name the file
        raise ValueError(f"{source}: {exc}") from None
    indent = 2 if args.pretty else None
    retimed = retimed_file(raw, result, payload is not None)
    if args.out:
        Path(args.out).write_text(json.dumps(retimed, indent=indent) + "\n")
    if args.json:
        print(json.dumps(report(result, uniform, optimal), indent=indent))
    elif not args.out:
        print(json.dumps(retimed, indent=indent))
    else:
        print(f"{args.out}: {result.duration_s:.3f} s (was {result.original_duration_s:.3f} s"
              + (f", uniform scaling {uniform:.3f} s" if uniform is not None else "")
              + f"), {'passes' if result.passes else 'still violates'}")
    return 0 if result.passes else 1
