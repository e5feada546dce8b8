"""``sloshless bench estop``: e-stops injected mid-transport (:mod:`sims.estop_bench`), the
stopping MPC vs the offline minimum-time stop from the same state."""

from __future__ import annotations

import argparse

import numpy as np

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.app.commands.bench._report import (
    common_flags,
    finite_or_none,
    injection_times,
    load_scenarios,
    progress,
    report,
)


def register(bench_sub: argparse._SubParsersAction) -> None:
    es = bench_sub.add_parser(
        "estop", help="e-stops injected mid-transport: the stopping MPC vs the minimum time",
        description="For each scenario and e-stop time, run nmpc on the twin, e-stop it and "
        "report the stop (time, distance, spill, slide) and the offline minimum-time stop "
        "from the same state (IPOPT, free final time, the same constraints).",
    )
    common_flags(es)
    es.add_argument("--at", default="1.0", metavar="SECONDS",
                    help="comma-separated e-stop times after the goal is given (default 1.0)")
    add_robot_option(es)
    es.set_defaults(func=run_estop)


def run_estop(args: argparse.Namespace) -> int:
    """``bench estop``: ``{"stops": [{scenario, at_s, speed_mps, stop_time_s, stop_distance_m,
    spilled, max_cup_slip_m, optimal_stop_time_s, stop_mpc_ticks, optimal_rest_time_s,
    model_rest_time_s}], "stop_time_s_p50", "stop_time_s_max", "ratio_to_optimal_p50",
    "ratio_exact_rest_p50", "spills"}`` (:mod:`sims.estop_bench`).

    Both ratios compare like with like: ``ratio_to_optimal_p50`` the stop's time to the loop's
    rest criteria on the twin over the optimum to the same criteria, ``ratio_exact_rest_p50``
    the stop's time to exact rest of the command chain over the optimum to exact rest."""
    from dataclasses import asdict

    from sloshless.sims.estop_bench import inject_estop

    try:
        scenarios = load_scenarios(args.scenarios)
        times = injection_times(args.at, "e-stop")
        robot = robot_model(getattr(args, "robot", None), "bench estop")
    except ValueError as exc:
        return error("bench estop", str(exc))
    stops = []
    for sc in scenarios:
        for t in times:
            r = inject_estop(sc, t, robot=robot)
            stops.append({k: finite_or_none(v) for k, v in asdict(r).items()})
            progress(args, f"{sc.name} @ {t:.2f} s: stop {r.stop_time_s} s, optimal "
                     f"{r.optimal_stop_time_s} s")
    done = [s["stop_time_s"] for s in stops if s["stop_time_s"] is not None]

    def _ratios(num: str, den: str) -> list[float]:
        return [s[num] / s[den] for s in stops if s[num] is not None and s[den]]

    ratios = _ratios("stop_time_s", "optimal_rest_time_s")
    exact = _ratios("model_rest_time_s", "optimal_stop_time_s")
    return report({
        "stops": stops,
        "stop_time_s_p50": float(np.median(done)) if done else None,
        "stop_time_s_max": max(done) if len(done) == len(stops) and done else None,
        "ratio_to_optimal_p50": float(np.median(ratios)) if ratios else None,
        "ratio_exact_rest_p50": float(np.median(exact)) if exact else None,
        "spills": sum(s["spilled"] for s in stops),
    })
