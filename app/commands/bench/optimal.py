"""``sloshless bench optimal``: the time-optimal transport per scenario (:mod:`sims.optimal_bench`)
vs the NMPC, replayed on the twin."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.app.commands.bench._report import (
    common_flags,
    finite_or_none,
    load_scenarios,
    report,
)


def register(bench_sub: argparse._SubParsersAction) -> None:
    op = bench_sub.add_parser(
        "optimal", help="the time-optimal transport per scenario vs the NMPC, replayed on the twin",
        description="For each scenario run nmpc on the twin, solve the time-optimal transport "
        "offline (IPOPT, free final time, direct multiple shooting, the NMPC's own constraints "
        "and limits, the goals reached by the runner's criteria, the base placement free) from "
        "the NMPC's run as the guess, and replay the optimum on the twin; print the times, "
        "their ratio and the replay's outcome. Scenarios with moving obstacles are excluded.",
    )
    common_flags(op)
    add_robot_option(op)
    op.add_argument("--n", type=int, default=100, metavar="N",
                    help="shooting intervals per goal (default 100: on straight-2m the optimal "
                    "time at 100 is within 0.03%% of 200's)")
    op.set_defaults(func=run_optimal)


def run_optimal(args: argparse.Namespace) -> int:
    """``bench optimal``: ``{"scenarios": [{scenario, optimal_time_s, nmpc_time_s, ratio,
    replay_reached, replay_time_s, replay_spilled, ...}], "excluded": [{scenario, reason}],
    "ratio_mean", "n_intervals"}`` (:mod:`sims.optimal_bench`). Each scenario's line on
    stderr unless ``--no-progress`` (a terminal or not: the solves take minutes)."""
    from dataclasses import asdict

    from sloshless.sims.optimal_bench import excluded_reason, optimal_reference

    if args.n < 2:
        return error("bench optimal", f"--n: at least 2, got {args.n}")
    try:
        scenarios = load_scenarios(args.scenarios)
        robot = robot_model(getattr(args, "robot", None), "bench optimal")
    except ValueError as exc:
        return error("bench optimal", str(exc))
    rows, excluded = [], []
    for sc in scenarios:
        reason = excluded_reason(sc)
        if reason is not None:
            excluded.append({"scenario": sc.name, "reason": reason})
            continue
        r = optimal_reference(sc, args.n, robot=robot)
        rows.append({k: finite_or_none(v) for k, v in asdict(r).items()})
        if not args.no_progress:
            print(f"{sc.name}: optimal {r.optimal_time_s} s, nmpc {r.nmpc_time_s} s, "
                  f"replay {r.replay_time_s} s (solve {r.solve_s:.0f} s, {r.ipopt_status})",
                  file=sys.stderr)
    ratios = [r["ratio"] for r in rows if r["ratio"] is not None]
    return report({
        "scenarios": rows,
        "excluded": excluded,
        "ratio_mean": float(np.mean(ratios)) if ratios else None,
        "n_intervals": args.n,
        "robot": robot.description.name,
    })
