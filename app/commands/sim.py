"""``sloshless sim run SCENARIO.yaml``: run a scenario headless on the pybullet twin."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.controller.registry import CONTROLLERS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="run scenarios on the pybullet twin, headless")
    sim_sub = p.add_subparsers(dest="sim_command", required=True, metavar="SUBCOMMAND")
    run_p = sim_sub.add_parser(
        "run", help="run one scenario file as fast as it computes and print its metrics",
        description="Run SCENARIO.yaml closed-loop (twin -> controller -> twin) and print the "
        "metrics: goals reached, spill, slosh, cup slip and tilt, speeds, timing.",
    )
    run_p.add_argument("scenario", metavar="SCENARIO.yaml", help="scenario file")
    run_p.add_argument("--json", action="store_true", help="print one JSON object")
    run_p.add_argument("--controller", choices=sorted(CONTROLLERS),
                       help="override the scenario's controller")
    run_p.add_argument("--plot", metavar="PNG", help="write a figure of the run")
    run_p.add_argument("--record", metavar="FILE.mcap", help="record the run to MCAP (twin "
                       "telemetry, commands, goals, predicted path; opens in Foxglove)")
    run_p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_robot_option(run_p)
    run_p.set_defaults(func=run)
    from sloshless.app.commands import sim_replay

    sim_replay.register(sim_sub)


def _close_recorders(hooks: list) -> str:
    """Finish the recordings; the error, if one could not be written."""
    for hook in hooks:
        try:
            hook.close()
        except OSError as exc:
            return str(exc)
    return ""


def run(args: argparse.Namespace) -> int:
    from sloshless.sims.runner import RunTrace, result_json, run_scenario
    from sloshless.sims.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        return error("sim run", str(exc))
    try:
        robot = robot_model(getattr(args, "robot", None), "sim run")
    except ValueError as exc:
        return error("sim run", str(exc))
    name = args.controller or scenario.controller
    trace = RunTrace() if args.plot else None
    hooks = []
    if args.record:
        from sloshless.sims.run_recording import RunRecorder

        try:
            hooks.append(RunRecorder(Path(args.record), scenario.name, name))
        except OSError as exc:
            return error("sim run", f"--record {args.record}: cannot write ({exc.strerror or exc})")
    try:
        result = run_scenario(scenario, name, progress=not args.no_progress and sys.stderr.isatty(),
                              trace=trace, hooks=hooks, robot=robot)
    except ImportError as exc:
        return error("sim run", f"controller {name!r} is not available ({exc})")
    except ValueError as exc:
        msg = str(exc)
        if not msg.startswith(("controller ", "scenario ")):  # raised by the controller itself
            msg = f"controller {name!r}: {msg}"
        return error("sim run", msg)
    finally:
        closed = _close_recorders(hooks)
    if closed:
        return error("sim run", f"--record {args.record}: {closed}")
    if args.plot:
        from sloshless.sims.plot import plot_run

        try:
            plot_run(trace, result, args.plot)
        except OSError as exc:
            return error("sim run", f"--plot {args.plot}: cannot write ({exc.strerror or exc})")
    if args.json:
        print(result_json(result))
    else:
        print(_summary(result))
    return 0


def _summary(r) -> str:
    lines = [f"{r.scenario} with {r.controller}: "
             f"{'all goals reached' if r.all_reached else 'NOT all goals reached'} "
             f"({r.stop_reason}); {'SPILLED' if r.spilled else 'no spill'}"]
    for g in r.goals:
        when = f"{g.time_s:.2f} s" if g.time_s is not None else "not given"
        err = (f", error {1e3 * g.pos_err_m:.1f} mm / {g.yaw_err_deg:.2f} deg"
               if g.pos_err_m is not None else "")
        why = f": {g.message}" if g.message and not g.reached else ""
        lines.append(f"  goal {g.index}: {'reached' if g.reached else 'missed'} after {when}{err}"
                     f"{why}")
    lines.append(f"  min spill margin {r.min_spill_margin:.3f}, "
                 f"max slosh {r.max_slosh_deg:.1f} deg, cup slip {1e3 * r.max_cup_slip_m:.2f} mm, "
                 f"tilt {r.max_cup_tilt_deg:.2f} deg"
                 f"{', CUP FELL' if r.cup_fell else ''}")
    lines.append(f"  tray max {r.max_tray_speed_mps:.2f} m/s, {r.max_tray_acc_mps2:.2f} m/s^2; "
                 f"{r.sim_time_s:.1f} s simulated in {r.wall_time_s:.1f} s "
                 f"({r.realtime_factor:.1f}x real time); controller {r.solve_ms_p50:.2f} ms p50, "
                 f"{r.solve_ms_p99:.2f} ms p99")
    return "\n".join(lines)
