"""``sloshless prepare [SCENARIO ...]``: build the scenarios' controllers into the code cache.

A controller is compiled once per payload, robot and configuration (the NMPC: tens of seconds
per variant on a small machine), then loaded from ``$SLOSHLESS_CACHE_DIR/nmpc`` in a fraction of
a second. ``prepare`` builds them ahead, in order (``--jobs 1``) or ``--jobs`` at a time in
processes of their own: for a container image, a new machine, or before the test suite, so that
no first goal waits for a build. Builders of the same library wait for each other
(:func:`controller.nmpc.codegen.build_lock`) rather than compile it twice.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

from sloshless.app.commands._args import add_robot_option, error, robot_file
from sloshless.controller.registry import CONTROLLERS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "prepare", help="build the scenarios' controllers into the code cache ahead of use",
        description="Build the controllers of SCENARIO (names of shipped scenarios or YAML "
        "paths; default: every shipped scenario) into the NMPC code cache "
        "($SLOSHLESS_CACHE_DIR/nmpc, default ~/.cache/sloshless/nmpc), so that their first goal "
        "starts at once.")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="shipped scenario names or YAML paths (default: all shipped)")
    p.add_argument("--controller", choices=sorted(CONTROLLERS),
                   help="build this controller (default: each scenario's own)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="builds at a time, each in a process of its own (default: the CPUs)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_robot_option(p)
    p.set_defaults(func=run)


def _build(path: str, controller: str | None, robot_path: str | None = None) -> dict:
    """Build ``path``'s controller for the robot of ``robot_path`` (default: the default robot;
    in a worker process); what happened, for the report."""
    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.robot_description import load_robot_description
    from sloshless.sims.loop import Scene, build_controller
    from sloshless.sims.scenario import ScenarioError, load_scenario

    t0 = time.perf_counter()
    try:
        scenario = load_scenario(path)
        name = controller or scenario.controller
        robot = RobotModel() if robot_path is None else \
            RobotModel(load_robot_description(robot_path))
        build_controller(name, robot, Scene.from_scenario(scenario))
    except (ScenarioError, ValueError, ImportError) as exc:
        return {"scenario": path, "ok": False, "error": str(exc).splitlines()[0],
                "seconds": round(time.perf_counter() - t0, 2)}
    return {"scenario": scenario.name, "controller": name, "ok": True,
            "seconds": round(time.perf_counter() - t0, 2)}


def run(args: argparse.Namespace) -> int:
    from sloshless.app.start import scenario_path
    from sloshless.controller.robot_description import DEFAULT_ROBOT_FILE
    from sloshless.sims.scenario import shipped_scenarios

    if args.jobs < 1:
        return error("prepare", f"--jobs must be at least 1, got {args.jobs}")
    robot = robot_file(args.robot)
    robot_path = None if robot == DEFAULT_ROBOT_FILE else str(robot)
    paths = ([scenario_path(s) for s in args.scenarios] if args.scenarios
             else shipped_scenarios())
    missing = [str(p) for p in paths if not Path(p).is_file()]
    if missing:
        return error("prepare", f"{missing[0]}: no such scenario file")
    t0 = time.perf_counter()
    results = []

    def report(r: dict) -> None:
        results.append(r)
        if not args.json:
            what = (f"{r['controller']} built in {r['seconds']:.1f} s" if r["ok"]
                    else f"error: {r['error']}")
            print(f"{r['scenario']}: {what}", file=sys.stderr if not r["ok"] else sys.stdout,
                  flush=True)

    if args.jobs == 1 or len(paths) == 1:  # in order, here
        for p in paths:
            report(_build(str(p), args.controller, robot_path))
    else:
        with ProcessPoolExecutor(max_workers=min(args.jobs, len(paths)),
                                 mp_context=get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(_build, str(p), args.controller, robot_path)
                                     for p in paths]):
                report(fut.result())
    failed = [r for r in results if not r["ok"]]
    if args.json:
        print(json.dumps({"built": len(results) - len(failed), "failed": len(failed),
                          "seconds": round(time.perf_counter() - t0, 2),
                          "results": results}, indent=2))
    return 1 if failed else 0
