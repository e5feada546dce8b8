"""``sloshless bench obstacles``: the shipped scenarios with obstacles and seeded random throws
at the tray (:mod:`sims.throws`) with ``nmpc``."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import common_flags, load_scenarios, report, show_progress


def register(bench_sub: argparse._SubParsersAction) -> None:
    ob = bench_sub.add_parser(
        "obstacles", help="the obstacle scenarios and seeded random throws at the tray (nmpc)",
        description="Run the shipped scenarios with obstacles, then the thrown-ball scenario "
        "with seeded random throws aimed at where the tray will be; print whether each "
        "reached its goal without a collision or a spill, and how many throws were dodged.",
    )
    common_flags(ob)
    ob.add_argument("--throws", type=int, default=10, metavar="N",
                    help="random throws (default 10; 0: none)")
    ob.add_argument("--seed", type=int, default=0, help="their random seed (default 0)")
    ob.add_argument("--blind", action="store_true",
                    help="the NMPC is not told about the obstacles (what they would do to it "
                    "without avoidance)")
    ob.set_defaults(func=run_obstacles)


def _obstacle_row(r) -> dict[str, Any]:
    times = [g.time_s for g in r.goals if g.time_s is not None]
    return {"scenario": r.scenario, "reached": r.all_reached, "collisions": r.collisions,
            "min_clearance_m": r.min_clearance_m, "spilled": r.spilled,
            "time_s": float(sum(times)) if r.all_reached else None}


def run_obstacles(args: argparse.Namespace) -> int:
    """``bench obstacles``: ``{"scenarios": [{scenario, reached, collisions, min_clearance_m,
    spilled, time_s}], "throws": {"n", "dodged", "spilled"}}``. A throw is *dodged* when the run
    reaches its goal with no contact between the ball and robot or payload; the throws are aimed
    (:func:`sims.throws.random_throws`) at the tray of the thrown-ball scenario carried without
    obstacles, hit times from 0.8 s to 2.0 s."""
    from sloshless.controller.kinematics import default_model
    from sloshless.sims.mpc_bench import nmpc_for
    from sloshless.sims.runner import RunTrace, run_scenario
    from sloshless.sims.scenario import load_scenario, scenarios_dir
    from sloshless.sims.throws import random_throws

    if args.throws < 0:
        return error("bench obstacles", "--throws must be >= 0")
    try:
        scenarios = [sc for sc in load_scenarios(args.scenarios) if sc.obstacles]
    except ValueError as exc:
        return error("bench obstacles", str(exc))
    robot = default_model()
    progress = show_progress(args)

    def run(sc, **kw):
        if args.blind:  # the scene's controllers are not told of its obstacles
            sc = sc.model_copy(update={"model": sc.model.model_copy(
                update={"obstacles_seen": False})})
        ctrl = nmpc_for(sc, robot)
        return run_scenario(sc, "nmpc", robot=robot, controller=ctrl, progress=progress, **kw)

    rows = [_obstacle_row(run(sc)) for sc in scenarios]
    throws = {"n": args.throws, "dodged": 0, "spilled": 0}
    if args.throws:
        base = load_scenario(scenarios_dir() / "thrown-ball.yaml")
        trace = RunTrace()
        run(base.model_copy(update={"obstacles": ()}), trace=trace)
        balls = random_throws(args.throws, args.seed, np.asarray(trace.t),
                              np.asarray(trace.p_tray), (0.8, 2.0))
        for ball in balls:
            r = run(base.model_copy(update={"obstacles": (ball,)}))
            throws["dodged"] += int(r.all_reached and r.collisions == 0)
            throws["spilled"] += int(r.spilled)
    return report({"scenarios": rows, "throws": throws}, with_machine=False)
