"""``sloshless bench retime``: retime seeded random MoveIt-style trajectories
(:mod:`controller.retime.random_paths`: 2-6 waypoints, 50-1000 points, arm only and with the
base, for the robot of ``--robot``: a fixed one's arm only) for each shipped payload; per
trajectory and in summary: ``solve_ms`` (p50/p99, and at 200 points; ``solve_cpu_ms`` the
process's CPU time, what ``solve_ms`` is on an idle core), the duration's ratio to the uniform
scaling (``ratio_to_uniform``: what ``sloshless retime`` returns, never above 1 as it falls back
on the uniform scaling; ``retimed_ratio_to_uniform``: TOPP-RA's own), passes, and the twin's
replay of the returned trajectory (``sloshless sim replay``: spilled, peak slip, fell;
``--no-replay`` skips it)."""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from sloshless.app.commands._args import add_robot_option, error, robot_model
from sloshless.app.commands.bench._report import report

#: The payloads: the default cup and every shipped scenario's own.
PAYLOADS: tuple[str, ...] = ("cup", "full-cup", "two-cups", "waiter", "seven")
POINTS: tuple[int, ...] = (50, 200, 500, 1000, 100, 200)


def register(bench_sub: argparse._SubParsersAction) -> None:
    p = bench_sub.add_parser(
        "retime", help="retime seeded random trajectories: solve time, ratio to the uniform "
        "scaling, passes",
        description="Generate seeded random joint-space trajectories (2-6 waypoints, 50-1000 "
        "points, arm only and with the base) for each shipped payload (cup, full-cup, two-cups, "
        "waiter, seven), retime each (sloshless retime) and find its uniform scaling; print "
        "per trajectory and in summary solve_ms p50/p99, the ratio to the uniform scaling and "
        "whether the retimed one passes check-trajectory.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument("--n", type=int, default=20, metavar="N",
                   help="trajectories (default 20), cycling through the payloads, arm/base "
                   "and the point counts")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--points", metavar="LIST",
                   help="comma-separated point counts to cycle through (default "
                   + ",".join(map(str, POINTS)) + ")")
    p.add_argument("--payloads", metavar="LIST",
                   help="comma-separated payloads (default " + ",".join(PAYLOADS) + ")")
    p.add_argument("--optimal", action="store_true",
                   help="also the optimum along each path (IPOPT, seconds each) and the ratio "
                   "to it")
    p.add_argument("--no-replay", action="store_true",
                   help="do not play the retimed trajectories on the twin (sloshless sim "
                   "replay: spills, slip over 5 mm, falls)")
    p.add_argument("--timing", choices=["spline", "totg"], default="spline",
                   help="how the original trajectories are timed: spline (each segment at 0.6 "
                   "of the rate limits, a cubic spline; default) or totg (time-optimal within "
                   "0.6 of the rate and acceleration limits, as MoveIt's default "
                   "parameterisation with its scaling factors)")
    p.add_argument("--no-progress", action="store_true", help="no line per trajectory on stderr")
    add_robot_option(p)
    p.set_defaults(func=run_retime)


def _ints(text: str | None, default: tuple[int, ...], flag: str) -> tuple[int, ...]:
    if text is None:
        return default
    try:
        out = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"{flag}: comma-separated integers, got {text!r}") from None
    if not out or any(n < 2 or n > 20000 for n in out):
        raise ValueError(f"{flag}: each between 2 and 20000, got {text!r}")
    return out


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def run_retime(args: argparse.Namespace) -> int:
    from sloshless.app.commands.bench.mpc import bench_payload
    from sloshless.controller.retime import prefer_uniform, retime, uniform_scaling
    from sloshless.controller.retime.random_paths import random_trajectory
    from sloshless.controller.trajectory_check import check_trajectory, parse_request

    if args.n < 1:
        return error("bench retime", f"--n: at least 1, got {args.n}")
    try:
        points = _ints(args.points, POINTS, "--points")
        names = tuple(x.strip() for x in args.payloads.split(",") if x.strip()) \
            if args.payloads else PAYLOADS
        payloads = {name: bench_payload(name) for name in names}
    except ValueError as exc:
        return error("bench retime", str(exc))
    if not payloads:
        return error("bench retime", "--payloads: none named")
    try:
        robot = robot_model(args.robot, "bench retime")
    except ValueError as exc:
        return error("bench retime", str(exc))
    mobile = robot.base_motion.moves
    rng = np.random.default_rng(args.seed)
    rows = []
    for i in range(args.n):
        name = names[i % len(names)]
        with_base = mobile and (i // len(names)) % 2 == 1
        n_points = points[(i // (2 * len(names))) % len(points)]
        waypoints = int(rng.integers(2, 7))
        data = random_trajectory(rng, n_points, waypoints, with_base, robot=robot,
                                 timing=args.timing)
        request = parse_request(data, source=f"trajectory {i}", arm=robot.joint_names)
        pl = payloads[name]
        original = check_trajectory(request, robot, payload=pl)
        t0 = time.perf_counter()
        try:
            res = retime(request, robot=robot, payload=pl, original=original)
        except ValueError as exc:  # a path no timing can carry this payload along
            rows.append({"index": i, "payload": name, "base": with_base, "points": n_points,
                         "waypoints": waypoints, "passes": False, "error": str(exc)})
            if not args.no_progress:
                print(f"[{i + 1}/{args.n}] {name}: {exc}", file=sys.stderr)
            continue
        wall_ms = 1e3 * (time.perf_counter() - t0)
        factor = uniform_scaling(request, robot, payload=pl, original=original)
        uniform = None if factor is None else factor * res.original_duration_s
        optimal = None
        if args.optimal:
            from sloshless.controller.retime.optimal import optimal_duration

            opt = optimal_duration(request, res, robot=robot)
            optimal = opt.duration_s if opt.success else None
        res = prefer_uniform(res, request, factor, robot, payload=pl)
        twin = None
        if not args.no_replay:
            from sloshless.sims.trajectory_replay import replay_trajectory

            twin = replay_trajectory(res.request, robot=robot, payload=pl)
        row = {
            "index": i, "payload": name, "base": with_base, "points": n_points,
            "waypoints": waypoints, "grid_points": int(res.s.size),
            "original_duration_s": res.original_duration_s,
            "original_passes": not original.spills,
            "duration_s": res.duration_s, "uniform_scaling_duration_s": uniform,
            "ratio_to_uniform": None if uniform is None else res.duration_s / uniform,
            "method": res.method, "retimed_duration_s": res.retimed_duration_s,
            "retimed_ratio_to_uniform": (None if uniform is None
                                         else res.retimed_duration_s / uniform),
            "optimal_duration_s": optimal,
            "ratio_to_optimal": None if optimal is None else res.duration_s / optimal,
            "solve_ms": res.solve_ms, "solve_cpu_ms": res.solve_cpu_ms,
            "check_ms": res.check_ms, "wall_ms": wall_ms,
            "rounds": res.iterations, "checks": res.checks, "passes": res.passes,
            "min_spill_margin": res.verdict.min_spill_margin,
            "violations": sorted({v.kind for v in res.verdict.violations}),
            "twin_passes": None if twin is None else twin.passes,
            "twin_spilled": None if twin is None else twin.spilled,
            "twin_max_slip_mm": None if twin is None else twin.max_slip_mm,
            "twin_fell": None if twin is None else twin.fell,
        }
        rows.append(row)
        if not args.no_progress:
            print(f"[{i + 1}/{args.n}] {name} {'base+arm' if with_base else 'arm'} "
                  f"{n_points} pts {waypoints} wp: {res.duration_s:.3f} s vs uniform "
                  f"{uniform if uniform is None else round(uniform, 3)} s, solve "
                  f"{res.solve_ms:.0f} ms, {'passes' if res.passes else 'FAILS'}"
                  + (f", optimum {optimal:.3f} s" if optimal is not None else "")
                  + (f", twin {'ok' if twin.passes else 'FAILS'} (slip {twin.max_slip_mm:.2f} mm"
                     f"{', spilled' if twin.spilled else ''})" if twin is not None else ""),
                  file=sys.stderr)
    done = [r for r in rows if "error" not in r]
    solve = [r["solve_ms"] for r in done]
    at200 = [r["solve_ms"] for r in done if r["points"] == 200]
    ratios = [r["ratio_to_uniform"] for r in done if r["ratio_to_uniform"] is not None]
    own = [r["retimed_ratio_to_uniform"] for r in done
           if r["retimed_ratio_to_uniform"] is not None]
    cpu200 = [r["solve_cpu_ms"] for r in done if r["points"] == 200]
    replayed = [r for r in done if r["twin_passes"] is not None]
    to_opt = [r["ratio_to_optimal"] for r in done if r["ratio_to_optimal"] is not None]
    return report({
        "trajectories": rows,
        "summary": {
            "n": len(rows),
            "passes": sum(r["passes"] for r in rows),
            "errors": len(rows) - len(done),
            "original_passes": sum(r["original_passes"] for r in done),
            "solve_ms_p50": _pct(solve, 50), "solve_ms_p99": _pct(solve, 99),
            "solve_ms_p50_200_points": _pct(at200, 50),
            "solve_ms_p99_200_points": _pct(at200, 99),
            "check_ms_p50": _pct([r["check_ms"] for r in done], 50),
            "ratio_to_uniform_mean": float(np.mean(ratios)) if ratios else None,
            "ratio_to_uniform_max": float(np.max(ratios)) if ratios else None,
            "ratio_to_uniform_mean_topp_ra": float(np.mean(own)) if own else None,
            "ratio_to_uniform_max_topp_ra": float(np.max(own)) if own else None,
            "uniform_won": sum(r["method"] == "uniform scaling" for r in done),
            "solve_cpu_ms_p50": _pct([r["solve_cpu_ms"] for r in done], 50),
            "solve_cpu_ms_p50_200_points": _pct(cpu200, 50),
            "twin_replayed": len(replayed),
            "twin_passes": sum(r["twin_passes"] for r in replayed),
            "twin_spills": sum(r["twin_spilled"] for r in replayed),
            "twin_max_slip_mm": max((r["twin_max_slip_mm"] for r in replayed), default=None),
            "ratio_to_optimal_mean": float(np.mean(to_opt)) if to_opt else None,
            "optimal_computed": len(to_opt),
            "seed": args.seed,
            "timing": args.timing,
        },
    })
