"""``sloshless bench fallback``: solver failures injected mid-transport
(:mod:`sims.fault_injection`): does the safe stop keep the cup (spill, slip, fall, stop time)."""

from __future__ import annotations

import argparse

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import (
    common_flags,
    finite_or_none,
    injection_times,
    load_scenarios,
    progress,
    report,
)


def register(bench_sub: argparse._SubParsersAction) -> None:
    fb = bench_sub.add_parser(
        "fallback", help="solver failures injected mid-transport: does the safe stop keep the cup",
        description="For each scenario and failure time, run nmpc on the twin, make every solve "
        "fail from then on and report how the safe stop ended (spill, slip, fall, stop time).",
    )
    common_flags(fb)
    fb.add_argument("--at", default="0.5,1.0,1.5,2.0", metavar="SECONDS",
                    help="comma-separated failure times after the goal is given (default "
                    "0.5,1.0,1.5,2.0)")
    fb.set_defaults(func=run_fallback)


def run_fallback(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from sloshless.controller.kinematics import default_model
    from sloshless.sims.fault_injection import inject_solver_failure

    try:
        scenarios = load_scenarios(args.scenarios)
        times = injection_times(args.at, "failure")
    except ValueError as exc:
        return error("bench fallback", str(exc))
    robot = default_model()
    runs = []
    for sc in scenarios:
        for t in times:
            r = inject_solver_failure(sc, t, robot=robot)
            d = {k: finite_or_none(v) for k, v in asdict(r).items()}
            d["safe"] = r.safe
            runs.append(d)
            progress(args, f"{sc.name} @ {t:.2f} s: {'safe' if r.safe else 'UNSAFE'}")
    return report({
        "runs": runs,
        "runs_total": len(runs),
        "unsafe": sum(not r["safe"] for r in runs),
        "spilled": sum(r["spilled"] for r in runs),
        "cup_fell": sum(r["cup_fell"] for r in runs),
    })
