"""``sloshless bench transport``: the transports with ``nmpc`` and ``baseline`` side by side
(time, spill, acceleration)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from sloshless.app.commands._args import error
from sloshless.app.commands.bench._report import common_flags, load_scenarios, report, show_progress


def register(bench_sub: argparse._SubParsersAction) -> None:
    tr = bench_sub.add_parser(
        "transport", help="nmpc vs baseline on the transports: time, spill, acceleration",
        description="Run each scenario with nmpc and with baseline and compare.",
    )
    common_flags(tr)
    tr.set_defaults(func=run_transport)


def _summary(d: dict) -> dict[str, Any]:
    goal_times = [g["time_s"] for g in d["goals"] if g["time_s"] is not None]
    return {
        "time_s": float(sum(goal_times)) if d["all_reached"] else None,
        "all_reached": d["all_reached"],
        "spilled": d["spilled"],
        "min_spill_margin": d["min_spill_margin"],
        "max_ee_acc_mps2": d["max_ee_acc_mps2"],
        "max_tray_acc_mps2": d["max_tray_acc_mps2"],
        "max_tray_speed_mps": d["max_tray_speed_mps"],
        "max_tray_tilt_deg": d["max_tray_tilt_deg"],
        "max_cup_slip_m": d["max_cup_slip_m"],
        "cup_fell": d["cup_fell"],
    }


def run_transport(args: argparse.Namespace) -> int:
    from sloshless.controller.kinematics import default_model
    from sloshless.sims.mpc_bench import nmpc_for
    from sloshless.sims.runner import run_scenario

    try:
        scenarios = load_scenarios(args.scenarios)
    except ValueError as exc:
        return error("bench transport", str(exc))
    robot = default_model()
    rows = []
    progress = show_progress(args)
    for sc in scenarios:
        nmpc = run_scenario(sc, "nmpc", robot=robot, controller=nmpc_for(sc, robot),
                            progress=progress).model_dump(mode="json")
        try:
            base = run_scenario(sc, "baseline", robot=robot, progress=progress)
        except (ImportError, ValueError) as exc:
            return error("bench transport", f"baseline controller: {exc}")
        a, b = _summary(nmpc), _summary(base.model_dump(mode="json"))
        ratio = (a["time_s"] / b["time_s"]) if (a["time_s"] and b["time_s"]) else None
        rows.append({"scenario": sc.name, "nmpc": a, "baseline": b, "time_ratio": ratio})
    ratios = [r["time_ratio"] for r in rows if r["time_ratio"] is not None]
    return report({
        "scenarios": rows,
        "time_ratio_mean": float(np.mean(ratios)) if ratios else None,
    })
