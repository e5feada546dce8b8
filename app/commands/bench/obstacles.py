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
    ob.add_argument("--warning", metavar="LO:HI",
                    help="draw each throw's warning (launch to hit, s) uniformly in LO:HI, "
                    "e.g. 0.3:1.5, and report the dodges per warning bin (default: 2 m of "
                    "flight, about 0.75 s)")
    ob.add_argument("--bins", type=int, default=4, metavar="K",
                    help="warning bins of equal width (default 4; with --warning)")
    ob.add_argument("--feasibility", action="store_true",
                    help="with --warning: for each throw not dodged, whether any dodge was "
                    "possible from the state at its launch (sims.dodge: IPOPT, a minute or so "
                    "each); the bins then count the feasible throws and the dodged among them")
    ob.add_argument("--blind", action="store_true",
                    help="the NMPC is not told about the obstacles (what they would do to it "
                    "without avoidance)")
    ob.set_defaults(func=run_obstacles)


def _obstacle_row(r) -> dict[str, Any]:
    times = [g.time_s for g in r.goals if g.time_s is not None]
    return {"scenario": r.scenario, "reached": r.all_reached, "collisions": r.collisions,
            "min_clearance_m": r.min_clearance_m, "spilled": r.spilled,
            "time_s": float(sum(times)) if r.all_reached else None}


def _warning(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--warning: LO:HI in seconds, e.g. 0.3:1.5, got {text!r}") from None
    if not 0.05 <= lo < hi <= 5.0:
        raise ValueError(f"--warning: 0.05 <= LO < HI <= 5 s, got {text!r}")
    return lo, hi


def _bins(throws: list[dict[str, Any]], lo: float, hi: float, k: int) -> list[dict[str, Any]]:
    """Per warning bin (``k`` of equal width on ``[lo, hi]``): throws, dodged, spilled; where
    the throws carry ``possible`` (``--feasibility``), the feasible ones (a dodged throw is) and
    the rate dodged among them."""
    edges = np.linspace(lo, hi, k + 1)
    out = []
    for i in range(k):
        inside = [t for t in throws if edges[i] <= t["warning_s"] < edges[i + 1]
                  or (i == k - 1 and t["warning_s"] == edges[-1])]
        row = {"warning_s": [round(float(edges[i]), 6), round(float(edges[i + 1]), 6)],
               "n": len(inside), "dodged": sum(t["dodged"] for t in inside),
               "spilled": sum(t["spilled"] for t in inside)}
        if any("possible" in t for t in inside):
            feasible = [t for t in inside if t["dodged"] or t.get("possible")]
            row["feasible"] = len(feasible)
            row["unknown"] = sum(t.get("possible") is None and not t["dodged"] for t in inside)
            row["dodged_of_feasible"] = (sum(t["dodged"] for t in feasible) / len(feasible)
                                         if feasible else None)
        out.append(row)
    return out


def run_obstacles(args: argparse.Namespace) -> int:
    """``bench obstacles``: ``{"scenarios": [{scenario, reached, collisions, min_clearance_m,
    spilled, time_s}], "throws": {"n", "dodged", "spilled"}}``. A throw is *dodged* when the run
    reaches its goal with no contact between the ball and robot or payload; the throws are aimed
    (:func:`sims.throws.random_throws`) at the tray of the thrown-ball scenario carried without
    obstacles, hit times from 0.8 s to 2.0 s. With ``--warning LO:HI`` each throw's warning (its
    flight from launch to the hit) is drawn in that range, and ``throws`` adds ``runs`` (per
    throw: ``warning_s``, ``dodged``, ``collisions``, ``spilled``) and ``by_warning`` (per bin:
    ``warning_s``, ``n``, ``dodged``, ``spilled``). With ``--feasibility`` each throw not dodged
    also gets ``possible`` (:func:`sims.dodge.dodge_possible`; a dodged one is possible),
    ``best_clearance_m`` and ``check_status``, and each bin ``feasible``, ``unknown`` (IPOPT did
    not converge) and ``dodged_of_feasible``."""
    from sloshless.controller.kinematics import default_model
    from sloshless.sims.dodge import LaunchState, dodge_possible
    from sloshless.sims.mpc_bench import nmpc_for
    from sloshless.sims.runner import RunTrace, run_scenario
    from sloshless.sims.scenario import load_scenario, scenarios_dir
    from sloshless.sims.throws import random_throws

    if args.throws < 0:
        return error("bench obstacles", "--throws must be >= 0")
    if not 1 <= args.bins <= 50:
        return error("bench obstacles", f"--bins: 1 to 50, got {args.bins}")
    if args.feasibility and not args.warning:
        return error("bench obstacles", "--feasibility: only with --warning")
    feasibility = args.feasibility
    try:
        warning = _warning(args.warning) if args.warning else None
        scenarios = [sc for sc in load_scenarios(args.scenarios) if sc.obstacles]
    except ValueError as exc:
        return error("bench obstacles", str(exc))
    robot = default_model()
    progress = show_progress(args)

    def run(sc, **kw):
        return run_with(sc, **kw)[0]

    def run_with(sc, **kw):
        if args.blind:  # the scene's controllers are not told of its obstacles
            sc = sc.model_copy(update={"model": sc.model.model_copy(
                update={"obstacles_seen": False})})
        ctrl = nmpc_for(sc, robot)
        return run_scenario(sc, "nmpc", robot=robot, controller=ctrl, progress=progress,
                            **kw), ctrl

    rows = [_obstacle_row(run(sc)) for sc in scenarios]
    throws = {"n": args.throws, "dodged": 0, "spilled": 0}
    if args.throws:
        base = load_scenario(scenarios_dir() / "thrown-ball.yaml")
        trace = RunTrace()
        run(base.model_copy(update={"obstacles": ()}), trace=trace)
        drawn = random_throws(args.throws, args.seed, np.asarray(trace.t),
                              np.asarray(trace.p_tray), (0.8, 2.0), warning)
        runs = []
        for throw in drawn:
            launch = LaunchState(throw.ball.launch_t)
            r, ctrl = run_with(base.model_copy(update={"obstacles": (throw.ball,)}),
                               hooks=[launch])
            dodged = bool(r.all_reached and r.collisions == 0)
            throws["dodged"] += int(dodged)
            throws["spilled"] += int(r.spilled)
            row = {"warning_s": throw.warning_s, "dodged": dodged,
                   "collisions": r.collisions, "spilled": bool(r.spilled)}
            if feasibility and not dodged and launch.x0 is not None:
                check = dodge_possible(ctrl, launch.x0, throw.ball, throw.t_hit)
                row.update(possible=check.possible, best_clearance_m=check.clearance_m,
                           check_status=check.status)
            elif feasibility:
                row["possible"] = True  # it was dodged
            runs.append(row)
        if warning is not None:
            throws["runs"] = runs
            throws["by_warning"] = _bins(runs, *warning, args.bins)
    return report({"scenarios": rows, "throws": throws}, with_machine=False)
