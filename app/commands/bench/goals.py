"""``sloshless bench goals``: random goals from random starts in a 6 x 6 m arena
(:mod:`sims.goals_bench`, nmpc, seeded)."""

from __future__ import annotations

import argparse

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.app.commands.bench._report import progress, report


def register(bench_sub: argparse._SubParsersAction) -> None:
    gl = bench_sub.add_parser(
        "goals", help="random goals from random starts in a 6 x 6 m arena (nmpc, seeded)",
        description="Draw N seeded random goals and starts, run each with nmpc on the twin; "
        "print how many were reached (level, at rest), spilled or stalled, and the times.",
    )
    gl.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    gl.add_argument("--n", type=int, default=10, help="goals (default 10)")
    gl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    gl.add_argument("--no-progress", action="store_true", help="no progress on stderr")
    add_robot_option(gl)
    gl.set_defaults(func=run_goals)


def run_goals(args: argparse.Namespace) -> int:
    """``bench goals``: ``{"n", "reached", "spilled", "stalls", "time_s_p50", "time_s_max",
    "failures"}`` (:mod:`sims.goals_bench`)."""
    from sloshless.sims import goals_bench

    if args.n < 1:
        return error("bench goals", f"--n: give at least 1 goal, got {args.n}")
    try:
        robot = robot_model(getattr(args, "robot", None), "bench goals")
    except ValueError as exc:
        return error("bench goals", str(exc))

    def on_goal(name: str, ok: bool) -> None:
        progress(args, f"{name}: {'reached' if ok else 'NOT reached'}")

    return report(goals_bench.run_goals(args.n, args.seed, robot=robot, progress=on_goal))
