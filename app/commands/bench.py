"""``sloshless bench``: benchmark figures as JSON.

``bench mpc`` runs the NMPC closed-loop on the pybullet twin over the shipped scenarios and reports
its solve times (the controller's whole step, every control tick), the same OCPs solved to
convergence by IPOPT with the exact Hessian on a sample of the ticks (CasADi's SX virtual machine,
not compiled; ``rti_uncompiled_ms_p50`` is the RTI step evaluated the same way, for a like-for-like
figure; ``rti_vs_ipopt_first_jerk_max`` how far the RTI's first jerk is from IPOPT's optimum;
``cpu_ms_*`` the CPU time of the step's own thread, which a machine shared with other work does
not inflate the way it inflates the wall-clock ``solve_ms_*``), and
every scenario's runner metrics; ``qp_backend`` says which QP backend ran (``native-hpipm`` or
``casadi-hpipm``, see :mod:`controller.nmpc.solver`). ``bench transport`` runs the transports
with ``nmpc`` and ``baseline`` side by side. ``bench obstacles`` runs the shipped scenarios with
obstacles and seeded random throws at the tray (:mod:`sims.throws`) with ``nmpc``.

``bench mpc --payload NAME_OR_FILE`` runs the scenarios with another payload on the tray (the
twin's and the model's): a YAML file whose ``payload:`` is the list of objects (a scenario file
works), ``cup`` (the default cup) or a shipped scenario's name (``waiter``: 4 objects, ``seven``);
each scenario's row says how many objects, liquids, states and constraint rows its NMPC had and
its own solve-time percentiles.

The NMPC plans with the scenario's model payload (``Scenario.model_payload()``): the friction the
twin really has (the objects' times ``twin.tray_friction`` on the tray), an explicit override
where the scenario gives one (``model:``), as STYLE.md asks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmark figures as JSON (mpc, transport)")
    bench_sub = p.add_subparsers(dest="bench_command", required=True, metavar="SUBCOMMAND")
    mpc = bench_sub.add_parser(
        "mpc", help="NMPC solve times in closed loop on the twin, vs IPOPT (exact Hessian)",
        description="Run the NMPC on the twin over the shipped scenarios; print solve-time "
        "percentiles, the IPOPT reference on sampled ticks and each scenario's metrics.",
    )
    _common(mpc)
    mpc.add_argument("--ipopt-samples", type=int, default=12, metavar="N",
                     help="ticks (spread over all runs) re-solved with IPOPT (default 12; 0: skip)")
    mpc.add_argument("--payload", metavar="NAME_OR_FILE",
                     help="run the scenarios with this payload instead of their own: "
                     "cup (the default cup), a shipped scenario's name (waiter, seven, ...) "
                     "or a YAML file with a payload: list")
    mpc.add_argument("--qp-backend", choices=("auto", "native", "casadi"), default=None,
                     help="the NMPC's HPIPM backend (solver.hpipm_backend; default: the "
                     "scenario's, else auto)")
    mpc.set_defaults(func=run_mpc)
    tr = bench_sub.add_parser(
        "transport", help="nmpc vs baseline on the transports: time, spill, acceleration",
        description="Run each scenario with nmpc and with baseline and compare.",
    )
    _common(tr)
    tr.set_defaults(func=run_transport)
    fb = bench_sub.add_parser(
        "fallback", help="solver failures injected mid-transport: does the safe stop keep the cup",
        description="For each scenario and failure time, run nmpc on the twin, make every solve "
        "fail from then on and report how the safe stop ended (spill, slip, fall, stop time).",
    )
    _common(fb)
    fb.add_argument("--at", default="0.5,1.0,1.5,2.0", metavar="SECONDS",
                    help="comma-separated failure times after the goal is given (default "
                    "0.5,1.0,1.5,2.0)")
    fb.set_defaults(func=run_fallback)
    es = bench_sub.add_parser(
        "estop", help="e-stops injected mid-transport: the stopping MPC vs the minimum time",
        description="For each scenario and e-stop time, run nmpc on the twin, e-stop it and "
        "report the stop (time, distance, spill, slide) and the offline minimum-time stop "
        "from the same state (IPOPT, free final time, the same constraints).",
    )
    _common(es)
    es.add_argument("--at", default="1.0", metavar="SECONDS",
                    help="comma-separated e-stop times after the goal is given (default 1.0)")
    es.set_defaults(func=run_estop)
    op = bench_sub.add_parser(
        "optimal", help="the time-optimal transport per scenario vs the NMPC, replayed on the twin",
        description="For each scenario run nmpc on the twin, solve the time-optimal transport "
        "offline (IPOPT, free final time, direct multiple shooting, the NMPC's own constraints "
        "and limits, the goals reached by the runner's criteria, the base placement free) from "
        "the NMPC's run as the guess, and replay the optimum on the twin; print the times, "
        "their ratio and the replay's outcome. Scenarios with moving obstacles are excluded.",
    )
    _common(op)
    op.add_argument("--n", type=int, default=100, metavar="N",
                    help="shooting intervals per goal (default 100: on straight-2m the optimal "
                    "time at 100 is within 0.03%% of 200's)")
    op.set_defaults(func=run_optimal)
    gl = bench_sub.add_parser(
        "goals", help="random goals from random starts in a 6 x 6 m arena (nmpc, seeded)",
        description="Draw N seeded random goals and starts, run each with nmpc on the twin; "
        "print how many were reached (level, at rest), spilled or stalled, and the times.",
    )
    gl.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    gl.add_argument("--n", type=int, default=10, help="goals (default 10)")
    gl.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    gl.add_argument("--no-progress", action="store_true", help="no progress on stderr")
    gl.set_defaults(func=run_goals)
    from app.commands import bench_telemetry

    bench_telemetry.register(bench_sub)
    ob = bench_sub.add_parser(
        "obstacles", help="the obstacle scenarios and seeded random throws at the tray (nmpc)",
        description="Run the shipped scenarios with obstacles, then the thrown-ball scenario "
        "with seeded random throws aimed at where the tray will be; print whether each "
        "reached its goal without a collision or a spill, and how many throws were dodged.",
    )
    _common(ob)
    ob.add_argument("--throws", type=int, default=10, metavar="N",
                    help="random throws (default 10; 0: none)")
    ob.add_argument("--seed", type=int, default=0, help="their random seed (default 0)")
    ob.add_argument("--blind", action="store_true",
                    help="the NMPC is not told about the obstacles (what they would do to it "
                    "without avoidance)")
    ob.set_defaults(func=run_obstacles)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object (the default)")
    p.add_argument("--scenarios", metavar="NAMES",
                   help="comma-separated scenario names or YAML paths (default: all shipped)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _error(cmd: str, msg: str) -> int:
    print(f"sloshless bench {cmd}: error: {msg}", file=sys.stderr)
    return 2


def _load(names: str | None):
    from sims.scenario import load_scenario, scenarios_dir, shipped_scenarios

    if not names:
        return [load_scenario(p) for p in shipped_scenarios()]
    out = []
    for name in (n.strip() for n in names.split(",") if n.strip()):
        path = name if name.endswith((".yaml", ".yml")) else scenarios_dir() / f"{name}.yaml"
        if not os.path.exists(path):
            known = ", ".join(p.stem for p in shipped_scenarios())
            raise ValueError(f"--scenarios: no scenario {name!r} (shipped: {known})")
        out.append(load_scenario(path))
    if not out:
        raise ValueError("--scenarios: no scenario named")
    return out


def _bench_payload(spec: str):
    """The payload of the shipped scenario named ``spec`` (``cup``: the default cup), or of the
    YAML file ``spec`` (a payload list or a scenario file).

    Raises:
        ValueError: neither, or a file that does not hold a valid payload (one line).
    """
    from controller.cup import CupConfig
    from controller.payload import Payload
    from sims.scenario import ScenarioError, load_payload, scenarios_dir

    if spec == "cup":
        return Payload.from_cup(CupConfig())
    shipped = scenarios_dir() / f"{spec}.yaml"
    path = shipped if "/" not in spec and shipped.is_file() else spec
    if not os.path.isfile(path):
        raise ValueError(f"--payload: {spec!r} is neither a file, 'cup' nor a shipped scenario")
    try:
        return load_payload(path)
    except ScenarioError as exc:
        raise ValueError(f"--payload: {exc}") from None


def _nmpc_for(scenario, robot, qp_backend: str | None = None):
    """The NMPC for ``scenario``, built as the runner and the service build it."""
    from sims.loop import Scene, build_controller

    scene = Scene.from_scenario(scenario)
    cfg = dict(scene.config_for("nmpc") or {})
    if qp_backend:
        cfg["solver"] = {**cfg.get("solver", {}), "hpipm_backend": qp_backend}
    return build_controller("nmpc", robot, scene, cfg)


def _machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "machine": platform.machine(),
            "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None}


#: Every how many ticks a problem is kept as a candidate for the IPOPT comparison.
RECORD_EVERY = 25


class _Recorder:
    """Wraps an RtiSolver's ``solve`` to keep a few of the problems it saw (for IPOPT)."""

    def __init__(self, solver, every: int) -> None:
        self.solver, self.every, self.n = solver, max(1, every), 0
        self.samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.stats: list = []
        self._solve = solver.solve

    def __call__(self, w, x0, P):
        self.n += 1
        if self.n % self.every == 0:
            self.samples.append((np.array(w), np.array(x0), np.array(P)))
        out = self._solve(w, x0, P)
        self.stats.append(out[1])
        return out


def run_mpc(args: argparse.Namespace) -> int:
    from controller.kinematics import default_model
    from controller.nmpc.hpipm_native import NativeUnavailableError
    from controller.nmpc.solver import RtiSolver
    from sims.runner import run_scenario

    try:
        scenarios = _load(args.scenarios)
        payload = _bench_payload(args.payload) if args.payload else None
    except ValueError as exc:
        return _error("mpc", str(exc))
    if args.ipopt_samples < 0:
        return _error("mpc", "--ipopt-samples must be >= 0")
    if payload is not None:
        from sims.scenario import ModelOverride

        scenarios = [sc.model_copy(update={"cup": None, "payload": payload,
                                           "model": ModelOverride()}) for sc in scenarios]
    robot = default_model()
    per, solve_ms, cpu_ms, recs, failures, ctrl = [], [], [], [], 0, None
    for sc in scenarios:
        try:
            ctrl = _nmpc_for(sc, robot, args.qp_backend)
        except NativeUnavailableError as exc:
            return _error("mpc", f"--qp-backend native: {exc}")
        rec = _Recorder(ctrl.solver, RECORD_EVERY if args.ipopt_samples else 10**9)
        ctrl.solver.solve = rec
        times: list[float] = []
        cpu: list[float] = []
        orig_step = ctrl.step

        def step(state, _orig=orig_step, _times=times, _c=ctrl, _cpu=cpu):
            t0 = time.thread_time()
            cmd = _orig(state)
            _cpu.append((time.thread_time() - t0) * 1e3)
            _times.append(_c.info.solve_ms)
            return cmd

        ctrl.step = step
        result = run_scenario(sc, "nmpc", robot=robot, controller=ctrl,
                              progress=not args.no_progress and sys.stderr.isatty())
        solve_ms.extend(times)
        cpu_ms.extend(cpu)
        failures += ctrl.info.failures
        recs.append((ctrl, rec))
        qp = [s.qp_ms for s in rec.stats]
        prep = [s.prepare_ms for s in rec.stats]
        d = result.model_dump(mode="json")
        d.update({"n_objects": len(ctrl.payload.objects),
                  "n_liquids": len(ctrl.payload.liquids()),
                  "nx": ctrl.solver.nx, "ng": ctrl.solver.ng,
                  "solve_ms_p50": _pct(times, 50), "solve_ms_p99": _pct(times, 99),
                  "cpu_ms_p50": _pct(cpu, 50), "cpu_ms_p99": _pct(cpu, 99),
                  "qp_ms_p50": _pct(qp, 50), "prepare_ms_p50": _pct(prep, 50),
                  "qp_iterations_mean": float(np.mean([s.qp_iterations for s in rec.stats]))
                  if rec.stats else 0.0,
                  "solver_failures": ctrl.info.failures})
        per.append(d)
    ipopt_ms, ipopt_iters, ipopt_ok, rti_vm_ms, jerk_gap = [], [], 0, [], []
    nlps: dict[str, Any] = {}  # one IPOPT problem per (payload, config)
    pool = [(c, s) for c, r in recs for s in r.samples]
    if pool and args.ipopt_samples:  # evenly spread over every run's recorded ticks
        idx = np.unique(np.linspace(0, len(pool) - 1, min(args.ipopt_samples, len(pool))).round())
        samples = [pool[int(i)] for i in idx]
    else:
        samples = []
    for c, (w, x0, P) in samples:
        key = c.payload.model_dump_json() + c.config.model_dump_json()
        if key not in nlps:
            vm = RtiSolver(c.model, c.path_constraints,
                           c.config.model_copy(update={"solver": c.config.solver.model_copy(
                               update={"codegen": False, "hpipm_backend": "casadi"})}))
            nlps[key] = (vm.build_ipopt(), vm)
        nlp, vm = nlps[key]
        b = vm.ipopt_bounds(x0)
        w_init = w.copy()
        w_init[: x0.size] = x0
        t0 = time.perf_counter()
        sol = nlp(x0=w_init, p=P.reshape(-1, order="F"), **b)
        ipopt_ms.append((time.perf_counter() - t0) * 1e3)
        st = nlp.stats()
        ipopt_iters.append(int(st.get("iter_count", 0)))
        ipopt_ok += bool(st.get("success", False))
        w_rti, st_vm = vm.solve(w, x0, P)  # the same RTI step, uncompiled (like for like)
        rti_vm_ms.append(st_vm.total_ms)
        j_ipopt = np.asarray(sol["x"]).ravel()[x0.size : x0.size + 8]
        jerk_gap.append(float(np.abs(w_rti[x0.size : x0.size + 8] - j_ipopt).max()))
    p50 = _pct(solve_ms, 50)
    ip50 = _pct(ipopt_ms, 50) if ipopt_ms else None
    out = {
        "solve_ms_p50": p50,
        "solve_ms_p99": _pct(solve_ms, 99),
        "solve_ms_max": max(solve_ms, default=0.0),
        "cpu_ms_p50": _pct(cpu_ms, 50),
        "cpu_ms_p99": _pct(cpu_ms, 99),
        "horizon_steps": ctrl.N if ctrl else None,
        "dt_s": ctrl.config.dt_s if ctrl else None,
        "horizon_s": ctrl.config.horizon_s if ctrl else None,
        "intervals_s": ctrl.config.intervals_s.tolist() if ctrl else None,
        "qp_solver": ctrl.config.solver.qp_solver if ctrl else None,
        "qp_backend": ctrl.solver.backend if ctrl else None,
        "compiled": bool(ctrl and ctrl.solver.compiled),
        "control_ticks": len(solve_ms),
        "ipopt_ms_p50": ip50,
        "ipopt_samples": len(ipopt_ms),
        "ipopt_iterations_mean": float(np.mean(ipopt_iters)) if ipopt_iters else None,
        "ipopt_converged": ipopt_ok,
        "speedup_vs_ipopt": (ip50 / p50) if (ip50 and p50) else None,
        "rti_uncompiled_ms_p50": _pct(rti_vm_ms, 50) if rti_vm_ms else None,
        "rti_vs_ipopt_first_jerk_max": max(jerk_gap) if jerk_gap else None,
        "failures": failures,
        "scenarios_ok": sum(_ok(d) for d in per),
        "scenarios": per,
        "machine": _machine(),
    }
    print(json.dumps(out))
    return 0


def _ok(d: dict) -> bool:
    return bool(d["all_reached"] and not d["spilled"] and not d["cup_fell"]
                and d["max_cup_slip_m"] <= 0.005)


def _pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else 0.0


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
    from controller.kinematics import default_model
    from sims.runner import run_scenario

    try:
        scenarios = _load(args.scenarios)
    except ValueError as exc:
        return _error("transport", str(exc))
    robot = default_model()
    rows = []
    progress = not args.no_progress and sys.stderr.isatty()
    for sc in scenarios:
        nmpc = run_scenario(sc, "nmpc", robot=robot, controller=_nmpc_for(sc, robot),
                            progress=progress).model_dump(mode="json")
        try:
            base = run_scenario(sc, "baseline", robot=robot, progress=progress)
        except (ImportError, ValueError) as exc:
            return _error("transport", f"baseline controller: {exc}")
        a, b = _summary(nmpc), _summary(base.model_dump(mode="json"))
        ratio = (a["time_s"] / b["time_s"]) if (a["time_s"] and b["time_s"]) else None
        rows.append({"scenario": sc.name, "nmpc": a, "baseline": b, "time_ratio": ratio})
    ratios = [r["time_ratio"] for r in rows if r["time_ratio"] is not None]
    print(json.dumps({
        "scenarios": rows,
        "time_ratio_mean": float(np.mean(ratios)) if ratios else None,
        "machine": _machine(),
    }))
    return 0


def _finite_or_none(v: Any) -> Any:
    return v if not isinstance(v, float) or np.isfinite(v) else None


def _injection_times(at: str, what: str) -> list[float]:
    """``--at``: comma-separated injection times (s), each finite and >= 0, at least one.

    Raises:
        ValueError: one line naming ``--at`` and what is wrong.
    """
    from app.commands._args import finite_number

    times = [finite_number(t.strip(), "--at") for t in at.split(",") if t.strip()]
    if not times or any(t < 0 for t in times):
        raise ValueError(f"--at: give {what} times >= 0 s, e.g. 0.5,1.0")
    return times


def run_fallback(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from controller.kinematics import default_model
    from sims.fault_injection import inject_solver_failure

    try:
        scenarios = _load(args.scenarios)
        times = _injection_times(args.at, "failure")
    except ValueError as exc:
        return _error("fallback", str(exc))
    robot = default_model()
    runs = []
    for sc in scenarios:
        for t in times:
            r = inject_solver_failure(sc, t, robot=robot)
            d = {k: _finite_or_none(v) for k, v in asdict(r).items()}
            d["safe"] = r.safe
            runs.append(d)
            if not args.no_progress and sys.stderr.isatty():
                print(f"{sc.name} @ {t:.2f} s: {'safe' if r.safe else 'UNSAFE'}", file=sys.stderr)
    print(json.dumps({
        "runs": runs,
        "runs_total": len(runs),
        "unsafe": sum(not r["safe"] for r in runs),
        "spilled": sum(r["spilled"] for r in runs),
        "cup_fell": sum(r["cup_fell"] for r in runs),
        "machine": _machine(),
    }))
    return 0


def run_estop(args: argparse.Namespace) -> int:
    """``bench estop``: ``{"stops": [{scenario, at_s, speed_mps, stop_time_s, stop_distance_m,
    spilled, max_cup_slip_m, optimal_stop_time_s, stop_mpc_ticks, optimal_rest_time_s,
    model_rest_time_s}], "stop_time_s_p50", "stop_time_s_max", "ratio_to_optimal_p50",
    "ratio_exact_rest_p50", "spills"}`` (:mod:`sims.estop_bench`).

    Both ratios compare like with like: ``ratio_to_optimal_p50`` the stop's time to the loop's
    rest criteria on the twin over the optimum to the same criteria, ``ratio_exact_rest_p50``
    the stop's time to exact rest of the command chain over the optimum to exact rest."""
    from dataclasses import asdict

    from controller.kinematics import default_model
    from sims.estop_bench import inject_estop

    try:
        scenarios = _load(args.scenarios)
        times = _injection_times(args.at, "e-stop")
    except ValueError as exc:
        return _error("estop", str(exc))
    robot = default_model()
    stops = []
    for sc in scenarios:
        for t in times:
            r = inject_estop(sc, t, robot=robot)
            stops.append({k: _finite_or_none(v) for k, v in asdict(r).items()})
            if not args.no_progress and sys.stderr.isatty():
                print(f"{sc.name} @ {t:.2f} s: stop {r.stop_time_s} s, optimal "
                      f"{r.optimal_stop_time_s} s", file=sys.stderr)
    done = [s["stop_time_s"] for s in stops if s["stop_time_s"] is not None]
    def _ratios(num: str, den: str) -> list[float]:
        return [s[num] / s[den] for s in stops if s[num] is not None and s[den]]

    ratios = _ratios("stop_time_s", "optimal_rest_time_s")
    exact = _ratios("model_rest_time_s", "optimal_stop_time_s")
    print(json.dumps({
        "stops": stops,
        "stop_time_s_p50": float(np.median(done)) if done else None,
        "stop_time_s_max": max(done) if len(done) == len(stops) and done else None,
        "ratio_to_optimal_p50": float(np.median(ratios)) if ratios else None,
        "ratio_exact_rest_p50": float(np.median(exact)) if exact else None,
        "spills": sum(s["spilled"] for s in stops),
        "machine": _machine(),
    }))
    return 0


def run_optimal(args: argparse.Namespace) -> int:
    """``bench optimal``: ``{"scenarios": [{scenario, optimal_time_s, nmpc_time_s, ratio,
    replay_reached, replay_time_s, replay_spilled, ...}], "excluded": [{scenario, reason}],
    "ratio_mean", "n_intervals"}`` (:mod:`sims.optimal_bench`)."""
    from dataclasses import asdict

    from controller.kinematics import default_model
    from sims.optimal_bench import excluded_reason, optimal_reference

    if args.n < 2:
        return _error("optimal", f"--n: at least 2, got {args.n}")
    try:
        scenarios = _load(args.scenarios)
    except ValueError as exc:
        return _error("optimal", str(exc))
    robot = default_model()
    rows, excluded = [], []
    for sc in scenarios:
        reason = excluded_reason(sc)
        if reason is not None:
            excluded.append({"scenario": sc.name, "reason": reason})
            continue
        r = optimal_reference(sc, args.n, robot=robot)
        rows.append({k: _finite_or_none(v) for k, v in asdict(r).items()})
        if not args.no_progress:
            print(f"{sc.name}: optimal {r.optimal_time_s} s, nmpc {r.nmpc_time_s} s, "
                  f"replay {r.replay_time_s} s (solve {r.solve_s:.0f} s, {r.ipopt_status})",
                  file=sys.stderr)
    ratios = [r["ratio"] for r in rows if r["ratio"] is not None]
    print(json.dumps({
        "scenarios": rows,
        "excluded": excluded,
        "ratio_mean": float(np.mean(ratios)) if ratios else None,
        "n_intervals": args.n,
        "machine": _machine(),
    }))
    return 0


def run_goals(args: argparse.Namespace) -> int:
    """``bench goals``: ``{"n", "reached", "spilled", "stalls", "time_s_p50", "time_s_max",
    "failures"}`` (:mod:`sims.goals_bench`)."""
    from sims import goals_bench

    if args.n < 1:
        return _error("goals", f"--n: give at least 1 goal, got {args.n}")

    def progress(name: str, ok: bool) -> None:
        if not args.no_progress and sys.stderr.isatty():
            print(f"{name}: {'reached' if ok else 'NOT reached'}", file=sys.stderr)

    out = goals_bench.run_goals(args.n, args.seed, progress=progress)
    print(json.dumps({**out, "machine": _machine()}))
    return 0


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
    from controller.kinematics import default_model
    from sims.runner import RunTrace, run_scenario
    from sims.scenario import load_scenario, scenarios_dir
    from sims.throws import random_throws

    if args.throws < 0:
        return _error("obstacles", "--throws must be >= 0")
    try:
        scenarios = [sc for sc in _load(args.scenarios) if sc.obstacles]
    except ValueError as exc:
        return _error("obstacles", str(exc))
    robot = default_model()
    progress = not args.no_progress and sys.stderr.isatty()

    def run(sc, **kw):
        ctrl = _nmpc_for(sc, robot)
        if args.blind:
            ctrl.set_obstacles = lambda obstacles: None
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
    print(json.dumps({"scenarios": rows, "throws": throws}))
    return 0
